//! The grasping environment on real rapier worlds: resets, observations, rewards, episode
//! ends, canonicalisation, determinism, bad input — and the scripted grasp that lifts.

use std::sync::Arc;

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_actor::env::{
    EnvError, EnvParams, GraspEnv, HandSetup, ObjectPool, ScriptedGrasp, StartCurriculum, VecEnv,
};
use unidex_common::env::{ObsConfig, ObsField};
use unidex_common::objects::{
    DecompositionCache, Mesh, ObjectParams, PointCloud, PreparedObject, bundled_set,
};

fn pool(categories: &[&str], scale: f32, per_category: usize) -> Arc<ObjectPool> {
    let manifest = bundled_set();
    let mut entries = Vec::new();
    for c in categories {
        let mut of_c = ObjectPool::select(&manifest, None, &[(*c).to_owned()], &[scale]);
        of_c.truncate(per_category);
        entries.extend(of_c);
    }
    let cache = DecompositionCache::new(std::env::temp_dir().join("unidex-test-cache"));
    Arc::new(ObjectPool::prepare(&entries, &ObjectParams::default(), &cache, &|| {}).unwrap())
}

fn hand() -> Arc<HandSetup> {
    Arc::new(HandSetup::shadow_hand(&ObsConfig::default()).unwrap())
}

#[test]
fn reset_settles_the_object_and_observations_follow_the_layout() {
    let pool = pool(&["box"], 0.08, 1);
    let hand = hand();
    let params = Arc::new(EnvParams::default());
    let mut env = GraspEnv::new(Arc::clone(&hand), Arc::clone(&pool), params, 0);
    env.reset().unwrap();
    let start = env.state().object;
    assert!(env.state().object_linvel.norm() < 0.01, "settled before the episode starts");
    assert!(start.translation.z > 0.0 && start.translation.z < 0.08, "resting on the table: {start:?}");
    let mut obs = vec![f32::NAN; hand.layout.len()];
    env.observe(&mut obs);
    assert!(obs.iter().all(|v| v.is_finite()), "every field is written");
    // The cloud the policy sees beside the vector: the object's own, at least as many points.
    assert_eq!(env.object().id, pool.id(0));
    assert!(env.object().cloud.points.len() >= hand.layout.cloud_points());
    assert_eq!(hand.layout.cloud_points(), 2048);
    // The hand, held above with zero actions at the open pose, leaves the object where it lies.
    let mut open = vec![0.0; hand.action_len()];
    hand.finger_actions(&vec![0.0; hand.model.dof()], &mut open[6..]);
    for _ in 0..120 {
        env.step(&open).unwrap();
    }
    let drift = (env.state().object.translation.vector - start.translation.vector).norm();
    assert!(drift < 1e-3, "the object stays put on the table (moved {drift} m in 2 s)");
}

#[test]
fn episodes_end_at_the_time_limit_and_reset_automatically() {
    let pool = pool(&["box", "cylinder"], 0.08, 1);
    let params = EnvParams { episode_steps: 25, ..EnvParams::default() };
    let hand = hand();
    let mut env = VecEnv::new(2, Arc::clone(&hand), pool, params).unwrap();
    let zeros = vec![0.0; 2 * hand.action_len()];
    for k in 1..=25 {
        env.step(&zeros).unwrap();
        assert_eq!(env.truncated().iter().all(|&t| t), k == 25, "step {k}");
    }
    let finished = env.drain_episodes();
    assert_eq!(finished.len(), 2);
    assert!(finished.iter().all(|e| e.length == 25 && !e.success && !e.sim_failure));
    let sum: f32 = finished[0].terms.values().iter().sum();
    assert!((sum - finished[0].episode_return).abs() < 1e-3, "the terms add up to the return");
    assert_eq!(env.env(0).episode_step(), 0, "auto-reset");
    assert_eq!(env.observations().len(), 2 * hand.layout.len());
    assert!(env.final_observations().iter().all(|v| v.is_finite()));
}

#[test]
fn same_seed_same_actions_give_a_bit_identical_trajectory() {
    let pool = pool(&["box", "cylinder"], 0.08, 1);
    let hand = hand();
    let params = EnvParams { episode_steps: 40, seed: 7, ..EnvParams::default() };
    let run = || {
        let mut env = VecEnv::new(2, Arc::clone(&hand), Arc::clone(&pool), params.clone()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut trace: Vec<u32> = Vec::new();
        for _ in 0..60 {
            let actions: Vec<f32> = (0..2 * hand.action_len()).map(|_| rng.random_range(-1.0..1.0)).collect();
            env.step(&actions).unwrap();
            trace.extend(env.observations().iter().chain(env.rewards()).map(|v| v.to_bits()));
        }
        trace
    };
    let (a, b) = (run(), run());
    assert_eq!(a.len(), b.len());
    assert!(a == b, "two runs differ at value {:?}", a.iter().zip(&b).position(|(x, y)| x != y));
    let other = EnvParams { seed: 8, ..params.clone() };
    let mut env = VecEnv::new(2, Arc::clone(&hand), Arc::clone(&pool), other).unwrap();
    env.step(&vec![0.0; 2 * hand.action_len()]).unwrap();
    let first: Vec<u32> = env.observations().iter().map(|v| v.to_bits()).collect();
    assert_ne!(&first[..], &a[..first.len()], "another seed, another episode");
}

#[test]
fn bad_actions_are_contained_and_counted() {
    let pool = pool(&["box"], 0.08, 1);
    let hand = hand();
    let mut env = VecEnv::new(1, Arc::clone(&hand), pool, EnvParams::default()).unwrap();
    let mut actions = vec![0.0; hand.action_len()];
    actions[0] = f32::NAN;
    actions[7] = f32::INFINITY;
    actions[8] = 5.0;
    for _ in 0..10 {
        env.step(&actions).unwrap();
    }
    let c = env.counters();
    assert_eq!(c.non_finite_actions, 20);
    assert_eq!(c.clamped_actions, 10);
    assert!(env.observations().iter().all(|v| v.is_finite()));
    assert!(matches!(env.step(&actions[..5]), Err(EnvError::ActionLength { .. })));
}

#[test]
fn observations_are_canonicalised_to_zero_object_goal_yaw() {
    let pool = pool(&["box"], 0.08, 1);
    let hand = hand();
    let layout = &hand.layout;
    for seed in 0..3 {
        let params = EnvParams { seed, ..EnvParams::default() };
        let env = VecEnv::new(1, Arc::clone(&hand), Arc::clone(&pool), params).unwrap();
        let obs = env.observations();
        let v = |f: ObsField| {
            let s = &obs[layout.range(f)];
            Vector3::new(s[0], s[1], s[2])
        };
        let o = &obs[layout.range(ObsField::ObjectRot)];
        let object_rot = UnitQuaternion::from_quaternion(Quaternion::new(o[0], o[1], o[2], o[3]));
        let goal = object_rot * v(ObsField::GoalRootPos);
        // The default goal is straight above, so the goal palm's finger direction sets the yaw.
        let g = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(
            &obs[layout.range(ObsField::GoalRootRot)],
        ));
        let fingers = object_rot * (UnitQuaternion::from_rotation_matrix(&g) * Vector3::z());
        let heading = if goal.xy().norm() > 1e-3 { goal } else { fingers };
        assert!(heading.y.abs() < 1e-4 && heading.x > 0.0, "seed {seed}: canonical heading {heading:?}");
    }
}

#[test]
fn the_hand_cannot_be_driven_through_the_table() {
    let pool = pool(&["box"], 0.08, 1);
    let hand = hand();
    let params = EnvParams::default();
    let floor = params.min_root_height;
    let mut env = GraspEnv::new(Arc::clone(&hand), pool, Arc::new(params), 0);
    env.reset().unwrap();
    let mut down = vec![0.0; hand.action_len()];
    down[2] = -1.0;
    for _ in 0..60 {
        env.step(&down).unwrap();
    }
    let z = env.state().root.translation.z;
    assert!(z > floor - 0.011, "the root stops near {floor} m, not below the table: {z}");
}

#[test]
fn a_degenerate_object_is_refused_with_its_id() {
    let flat = Mesh::new(
        vec![[0.0, 0.0, 0.0].into(), [0.05, 0.0, 0.0].into(), [0.0, 0.05, 0.0].into()],
        vec![[0, 1, 2]],
    );
    let object = PreparedObject {
        id: "pancake-000-s0.08".into(),
        mesh: flat.clone(),
        pieces: vec![flat],
        cloud: PointCloud { points: vec![[0.0, 0.0, 0.0].into(); 2048], normals: vec![Vector3::z(); 2048] },
    };
    let pool = Arc::new(ObjectPool::new(vec![object]).unwrap());
    let err =
        VecEnv::new(1, hand(), pool, EnvParams::default()).err().expect("a flat object cannot be simulated");
    assert!(err.to_string().contains("pancake-000-s0.08"), "{err}");
}

#[test]
fn the_scripted_grasp_lifts_boxes_and_cylinders() {
    let pool = pool(&["box", "cylinder"], 0.08, 2);
    let hand = hand();
    let params = EnvParams::default();
    let envs = 4;
    let mut env = VecEnv::new(envs, Arc::clone(&hand), pool, params.clone()).unwrap();
    let mut policy = ScriptedGrasp::new(&hand, &params, envs);
    let (a_len, o_len) = (hand.action_len(), hand.layout.len());
    let mut actions = vec![0.0; envs * a_len];
    for _ in 0..params.episode_steps {
        for i in 0..envs {
            let step = env.env(i).episode_step();
            policy.act(
                i,
                step,
                &env.observations()[i * o_len..(i + 1) * o_len],
                &hand,
                &mut actions[i * a_len..(i + 1) * a_len],
            );
        }
        env.step(&actions).unwrap();
    }
    let episodes = env.drain_episodes();
    assert_eq!(episodes.len(), envs);
    let lifted = episodes.iter().filter(|e| e.success).count();
    assert!(lifted >= 3, "the scripted grasp lifts most boxes and cylinders to the target: {episodes:#?}");
}

/// The committed learning task (issue 4): the box-000-s0.10 side grasp, approached outward.
fn learning_task() -> EnvParams {
    serde_json::from_str(include_str!("../../docs/learning/lift-box-0.10-reach.json")).unwrap()
}

#[test]
fn an_outward_start_backs_the_open_hand_away_from_the_object_along_its_goal() {
    let pool = pool(&["box"], 0.10, 1);
    let hand = hand();
    let params = EnvParams { start_at_goal: 0.0, near_clearance: None, ..learning_task() };
    let mut env = GraspEnv::new(Arc::clone(&hand), Arc::clone(&pool), Arc::new(params.clone()), 0);
    env.reset().unwrap();
    let s = env.state();
    let goal_root = s.object * env.goal().unwrap().root_in_object;
    let out = goal_root.translation.vector - s.object.translation.vector;
    let offset = s.root.translation.vector - goal_root.translation.vector;
    assert!((offset.norm() - params.hand_clearance).abs() < 1e-3, "{offset}");
    assert!(offset.normalize().dot(&out.normalize()) > 0.999, "{offset} is not along {out}");
    assert!(out.z < out.xy().norm(), "the task's goal grasps the box from the side: {out}");
    assert!(s.joints.iter().all(|q| q.abs() < 0.02), "open: {:?}", s.joints);

    // With a near clearance the distance is drawn between the two, along the same line.
    let params = EnvParams { start_at_goal: 0.0, near_clearance: Some(0.01), ..learning_task() };
    let mut env = GraspEnv::new(hand, pool, Arc::new(params.clone()), 1);
    let distances: Vec<f32> = (0..6)
        .map(|_| {
            env.reset().unwrap();
            let s = env.state();
            let goal_root = s.object * env.goal().unwrap().root_in_object;
            (s.root.translation.vector - goal_root.translation.vector).norm()
        })
        .collect();
    assert!(distances.iter().all(|d| (0.0099..=params.hand_clearance + 1e-4).contains(d)), "{distances:?}");
    assert!(distances.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-3), "drawn, not fixed: {distances:?}");
}

#[test]
fn the_learning_task_is_feasible_with_the_fingers_left_at_action_zero() {
    // The reach opens the hand on the way in and closes it at the goal: a policy that moves
    // only the root (the scripted one, its finger actions all 0) picks the box up.
    let pool = pool(&["box"], 0.10, 1);
    let hand = hand();
    let params = EnvParams { start_at_goal: 0.0, near_clearance: None, ..learning_task() };
    assert!(params.finger_actions.reaches());
    let mut env = VecEnv::new(1, Arc::clone(&hand), pool, params.clone()).unwrap();
    let mut policy = ScriptedGrasp::new(&hand, &params, 1);
    (policy.approach_steps, policy.close_steps) = (12, 25);
    let mut action = vec![0.0; hand.action_len()];
    for _ in 0..params.episode_steps {
        let step = env.env(0).episode_step();
        policy.act(0, step, env.observations(), &hand, &mut action);
        assert!(action[6..].iter().all(|&a| a == 0.0), "the fingers are never commanded");
        env.step(&action).unwrap();
    }
    let episode = &env.drain_episodes()[0];
    assert!(episode.success, "{episode:#?}");
}

#[test]
fn the_start_curriculum_moves_out_as_the_grasp_succeeds_from_its_edge() {
    // The scripted grasp succeeds from the first frontier's 1 cm, so the first round of band
    // episodes promotes it by one step.
    let pool = pool(&["box"], 0.10, 1);
    let hand = hand();
    let curriculum = StartCurriculum { first: 0.01, step: 0.02, band_share: 1.0, promote_at: 0.5, window: 2 };
    let params = EnvParams {
        start_at_goal: 0.0,
        near_clearance: None,
        curriculum: Some(curriculum),
        ..learning_task()
    };
    let envs = 2;
    let mut env = VecEnv::new(envs, Arc::clone(&hand), pool, params.clone()).unwrap();
    let mut policy = ScriptedGrasp::new(&hand, &params, envs);
    (policy.approach_steps, policy.close_steps) = (12, 25);
    let (a_len, o_len) = (hand.action_len(), hand.layout.len());
    let mut actions = vec![0.0; envs * a_len];
    let mut round = || {
        for _ in 0..params.episode_steps {
            for i in 0..envs {
                let step = env.env(i).episode_step();
                let obs = &env.observations()[i * o_len..(i + 1) * o_len];
                policy.act(i, step, obs, &hand, &mut actions[i * a_len..(i + 1) * a_len]);
            }
            env.step(&actions).unwrap();
        }
        (env.drain_episodes(), env.start_limit().unwrap())
    };
    let (first, limit) = round();
    assert!(first.iter().all(|e| e.success && e.start_clearance <= 0.01), "{first:#?}");
    assert_eq!(limit, 0.03, "two band successes of two move the frontier one step");
    // The episodes that began as the first ended were drawn under the old frontier; the round
    // after them is drawn in the new band, beyond it.
    round();
    let (third, limit) = round();
    assert!(third.iter().all(|e| (0.01..=0.03).contains(&e.start_clearance)), "{third:#?}");
    // They are the new band's first window: half of it succeeding moves the frontier on to
    // hand_clearance.
    let successes = third.iter().filter(|e| e.success).count();
    assert_eq!(limit, if successes >= 1 { 0.05 } else { 0.03 }, "{third:#?}");
}

#[test]
fn an_episode_started_at_the_goal_begins_in_the_grasp_and_says_so() {
    let pool = pool(&["box"], 0.08, 1);
    let hand = hand();
    let params = EnvParams { episode_steps: 5, start_at_goal: 1.0, ..EnvParams::default() };
    let mut env = VecEnv::new(1, Arc::clone(&hand), Arc::clone(&pool), params).unwrap();
    let obs = env.observations().to_vec();
    let read = |f: ObsField| &obs[hand.layout.range(f)];
    let (joints, goal) = (read(ObsField::JointPos), read(ObsField::GoalJoints));
    let off = joints.iter().zip(goal).map(|(q, g)| (q - g).abs()).fold(0.0f32, f32::max);
    assert!(off < 1e-4, "the joints start at the goal's (max difference {off})");
    let hold: Vec<f32> = read(ObsField::PrevAction).to_vec();
    for _ in 0..5 {
        env.step(&hold).unwrap();
    }
    let e = env.drain_episodes();
    assert!(e.len() == 1 && e[0].started_at_goal, "{e:?}");

    // The default starts above the object, and says so too.
    let mut env =
        VecEnv::new(1, Arc::clone(&hand), pool, EnvParams { episode_steps: 5, ..EnvParams::default() })
            .unwrap();
    for _ in 0..5 {
        env.step(&vec![0.0; hand.action_len()]).unwrap();
    }
    assert!(!env.drain_episodes()[0].started_at_goal);
}

#[test]
fn smoothing_applies_a_blend_of_the_new_action_and_the_last_applied_one() {
    let pool = pool(&["box"], 0.08, 1);
    let hand = hand();
    let params = EnvParams { action_smoothing: 0.25, ..EnvParams::default() };
    let mut env = VecEnv::new(1, Arc::clone(&hand), pool, params).unwrap();
    let first = env.observations()[hand.layout.range(ObsField::PrevAction)].to_vec();
    let action = vec![1.0; hand.action_len()];
    env.step(&action).unwrap();
    let applied = env.observations()[hand.layout.range(ObsField::PrevAction)].to_vec();
    for (k, (a, h)) in applied.iter().zip(&first).enumerate() {
        assert!((a - (0.25 + 0.75 * h)).abs() < 1e-6, "actuator {k}: applied {a}, held {h}");
    }
    // The first step's "previous action" holds the fingers at their start angles (zero).
    let mut targets = vec![0.0; hand.actuation.finger_count()];
    hand.finger_targets(&first[6..], &mut targets);
    assert!(targets.iter().all(|t| t.abs() < 1e-5), "{targets:?}");
}

/// Placed goals: each reset drops the goal's object in the goal's resting orientation turned
/// about the vertical alone, the goal turns with it, and a set the pool cannot serve is refused.
#[test]
fn a_placed_goal_drops_its_object_as_it_rested_at_a_random_yaw() {
    use unidex_actor::env::PlacedGoal;
    use unidex_common::env::Goal;

    let pool = pool(&["box"], 0.08, 2);
    let hand = hand();
    let mut env = GraspEnv::new(Arc::clone(&hand), Arc::clone(&pool), Arc::new(EnvParams::default()), 3);
    // Resting on a side: a quarter turn about x.
    let rest = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::FRAC_PI_2);
    let root_in_object = nalgebra::Isometry3::translation(0.0, 0.0, 0.12);
    let goal = Goal { root_in_object, joints: vec![0.1; hand.model.dof()] };
    let placed = PlacedGoal { object: 1, rest, goal: goal.clone() };
    let far = PlacedGoal { object: 2, ..placed.clone() };
    assert!(env.set_placed_goals(Some(Arc::from(vec![far]))).is_err(), "object 2 is outside a pool of 2");
    assert!(env.set_placed_goals(Some(Arc::from(Vec::new()))).is_err(), "an empty set");
    env.set_placed_goals(Some(Arc::from(vec![placed]))).unwrap();
    let mut yaws = Vec::new();
    for _ in 0..3 {
        env.reset().unwrap();
        assert_eq!(env.object().id, pool.id(1));
        let object = env.state().object;
        // The settled orientation differs from the resting one by a turn about z only.
        let turn = object.rotation * rest.inverse();
        let tilt = (turn * Vector3::z()).angle(&Vector3::z());
        assert!(tilt < 0.05, "tilted {tilt} rad away from the resting orientation");
        yaws.push(turn.euler_angles().2);
        // The hand's goal, and so its start, is in the object's frame.
        let goal_world = object * root_in_object;
        let start = env.state().root.translation.vector;
        assert!((start - goal_world.translation.vector).norm() > 0.05, "the hand starts away from its goal");
    }
    assert!(yaws.windows(2).any(|w| (w[0] - w[1]).abs() > 0.1), "random yaws: {yaws:?}");
}
