//! One grasping environment: reset (object dropped and settled, hand above it), step
//! (action → physics → observation, reward, episode end), with its episode statistics.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_common::env::{EpisodeStats, Goal, ObsField, RewardInputs, RewardTerms, reward_terms};
use unidex_common::objects::PreparedObject;
use unidex_common::sim::{SimState, Tabletop, TopDownGrasp, drop_and_settle, uniform_rotation};

use super::canonical::YawFrame;
use super::object_pool::ObjectPool;
use super::{EnvError, EnvParams, HandSetup};

/// What one step of one environment produced.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// The step's reward r.
    pub reward: f32,
    /// Its terms.
    pub terms: RewardTerms,
    /// The episode ended at its time limit (or its world failed): bootstrap from the final
    /// observation.
    pub truncated: bool,
    /// Statistics of the episode that just ended, if one did.
    pub episode: Option<EpisodeStats>,
}

/// Where an episode began: with the environment's parameters, pool and goal, this and the
/// episode's actions determine every state of it (what a recording stores to re-simulate).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeOrigin {
    /// The environment's generator stream.
    pub stream: u64,
    /// The generator's word position when the reset began.
    pub rng_word_pos: u128,
    /// Episodes this environment started before this one.
    pub episode: u64,
    /// The object's index in the pool.
    pub object_index: usize,
    /// The start curriculum's frontier at the reset (`EnvParams::curriculum`), if there is one.
    pub start_limit: Option<f32>,
}

/// A goal grasp with the object placement it was made for: what `env rollout --policy
/// replay-goal` draws its episodes from (a synthesis dataset's valid grasps).
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedGoal {
    /// The object's index in the environment's pool.
    pub object: usize,
    /// The object's resting orientation when the grasp was made; an episode drops it so, turned
    /// by a random yaw about the vertical.
    pub rest: UnitQuaternion<f32>,
    /// The grasp, in the object's frame (it turns with the object).
    pub goal: Goal,
}

/// Counters of bad input an environment absorbed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct EnvCounters {
    /// Action values that were NaN or infinite (replaced by 0).
    pub non_finite_actions: u64,
    /// Action values outside [−1, 1] (clamped).
    pub clamped_actions: u64,
    /// Steps whose physics went non-finite (rolled back, episode ended).
    pub sim_failures: u64,
}

impl std::ops::AddAssign for EnvCounters {
    /// Field-wise sum, for totals over environments.
    fn add_assign(&mut self, other: Self) {
        self.non_finite_actions += other.non_finite_actions;
        self.clamped_actions += other.clamped_actions;
        self.sim_failures += other.sim_failures;
    }
}

/// One environment. Holds its own seeded generator: the same seed and the same actions give a
/// bit-identical trajectory.
pub struct GraspEnv {
    hand: Arc<HandSetup>,
    pool: Arc<ObjectPool>,
    params: Arc<EnvParams>,
    rng: ChaCha8Rng,
    stream: u64,
    /// Resets so far.
    resets: u64,
    world: Option<Tabletop>,
    goal_override: Option<Goal>,
    /// Placed goals every reset draws one of (object, orientation and goal together).
    placed_goals: Option<Arc<[PlacedGoal]>>,
    /// The start curriculum's frontier for the next reset (`None` without a curriculum).
    start_limit: Option<f32>,
    episode: Episode,
    state: SimState,
    counters: EnvCounters,
    scratch: Scratch,
}

/// Per-episode values.
#[derive(Clone, Debug, Default)]
struct Episode {
    origin: EpisodeOrigin,
    /// The object on the table (none before the first reset).
    object: Option<Arc<PreparedObject>>,
    step: u32,
    target: Point3<f32>,
    goal: Option<Goal>,
    goal_links: Vec<Point3<f32>>,
    yaw: YawFrame,
    stats: EpisodeStats,
    prev_action: Vec<f32>,
    prev_tips: Vec<Isometry3<f32>>,
    tip_vel: Vec<(Vector3<f32>, Vector3<f32>)>,
}

/// Buffers reused every step.
#[derive(Clone, Debug, Default)]
struct Scratch {
    action: Vec<f32>,
    fingers: Vec<f32>,
    poses: Vec<Isometry3<f32>>,
    tips: Vec<Point3<f32>>,
    links_in_object: Vec<Point3<f32>>,
    efforts: Vec<f32>,
    wrenches: Vec<(Vector3<f32>, Vector3<f32>)>,
}

impl GraspEnv {
    /// A new environment; the world is built at the first [`GraspEnv::reset`]. `stream`
    /// separates environments sharing `params.seed`.
    pub fn new(hand: Arc<HandSetup>, pool: Arc<ObjectPool>, params: Arc<EnvParams>, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        rng.set_stream(stream);
        let links = hand.model.links.len();
        let start_limit = params.curriculum.as_ref().map(|c| c.first);
        let scratch = Scratch {
            action: vec![0.0; hand.action_len()],
            fingers: vec![0.0; hand.actuation.finger_count()],
            poses: vec![Isometry3::identity(); links],
            efforts: vec![0.0; 6 + hand.model.dof()],
            ..Scratch::default()
        };
        Self {
            hand,
            pool,
            params,
            rng,
            stream,
            resets: 0,
            world: None,
            goal_override: None,
            placed_goals: None,
            start_limit,
            episode: Episode::default(),
            state: SimState::default(),
            counters: EnvCounters::default(),
            scratch,
        }
    }

    /// Use this goal for every following episode instead of the default top grasp.
    pub fn set_goal(&mut self, goal: Option<Goal>) {
        self.goal_override = goal;
    }

    /// Draw every following episode from `goals` (uniformly): its object, dropped in the
    /// goal's resting orientation turned by a random yaw, and its goal. `None` goes back to
    /// random objects and orientations. Refuses an empty set or an object outside the pool.
    pub fn set_placed_goals(&mut self, goals: Option<Arc<[PlacedGoal]>>) -> Result<(), EnvError> {
        if let Some(g) = &goals {
            if g.is_empty() {
                return Err(EnvError::Params("the set of placed goals is empty".into()));
            }
            if let Some(bad) = g.iter().find(|g| g.object >= self.pool.len()) {
                return Err(EnvError::Params(format!(
                    "a placed goal's object {} is outside the pool of {}",
                    bad.object,
                    self.pool.len()
                )));
            }
        }
        self.placed_goals = goals;
        Ok(())
    }

    /// Starts a new episode: a random object of the pool in a random orientation (or a placed
    /// goal's, see [`GraspEnv::set_placed_goals`]), dropped and settled (not counted as steps),
    /// the hand away from its goal as [`EnvParams::approach`] says.
    pub fn reset(&mut self) -> Result<(), EnvError> {
        let (rng_word_pos, start_limit) = (self.rng.get_word_pos(), self.start_limit);
        let placed =
            self.placed_goals.as_ref().map(|goals| goals[self.rng.random_range(0..goals.len())].clone());
        let index = match &placed {
            Some(p) => p.object,
            None => self.rng.random_range(0..self.pool.len()),
        };
        let object = Arc::clone(self.pool.get(index)?);
        // A fresh world per episode: rapier's contact and solver caches carry history, and an
        // episode must depend only on its seed and its actions (replay re-simulates it).
        let sim_error = |e| EnvError::Sim { object: object.id.clone(), source: e };
        let mut world =
            Tabletop::new(&self.hand.model, &object.pieces, &self.params.sim).map_err(sim_error)?;
        let rotation = match (&placed, self.params.drop_rotation) {
            (Some(p), _) => {
                let yaw = self.rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * p.rest
            }
            (None, Some([w, x, y, z])) => UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            (None, None) => uniform_rotation(&mut self.rng),
        };
        // Settle first, with the hand well out of the way; then place it over the object.
        drop_and_settle(
            &mut world,
            &object.mesh,
            rotation,
            self.params.drop_height,
            self.params.settle_max_steps,
        )
        .map_err(sim_error)?;
        let zeros = vec![0.0; self.hand.model.dof()];
        world.state(&mut self.state);
        let settled = self.state.object;
        let start = Point3::from(settled.translation.vector);
        let given =
            placed.as_ref().map(|p| &p.goal).or(self.goal_override.as_ref()).or(self.params.goal.as_ref());
        let goal = match given {
            Some(goal) => {
                if goal.joints.len() != self.hand.model.dof() {
                    return Err(EnvError::Params(format!(
                        "the goal has {} joint angles; the hand has {} joints",
                        goal.joints.len(),
                        self.hand.model.dof()
                    )));
                }
                goal.clone()
            }
            None => {
                let world_vertices: Vec<Point3<f32>> =
                    object.mesh.vertices.iter().map(|v| settled * v).collect();
                let across = grasp_heading(&world_vertices, &start, self.rng.random_bool(0.5));
                let grasp = &self.params.default_goal;
                let top = world_vertices.iter().map(|v| v.z).fold(f32::NEG_INFINITY, f32::max);
                // Reach so the far edge lies under the fingers' first joints.
                let half_width =
                    world_vertices.iter().map(|v| (v - start).xy().dot(&across.xy())).fold(0.0, f32::max);
                let squeeze = TopDownGrasp {
                    reach: (grasp.reach_to_far_edge - half_width).max(grasp.min_reach),
                    ..grasp.squeeze.clone()
                };
                let yaw = across.y.atan2(across.x);
                let root = yawed(&squeeze.root_pose(&start, top), yaw, &settled);
                let fingers = squeeze.closed_fingers(&self.hand.actuation).map_err(sim_error)?;
                let mut joints = vec![0.0; self.hand.model.dof()];
                self.hand.actuation.expand(&fingers, &mut joints)?;
                Goal { root_in_object: settled.inverse() * root, joints }
            }
        };
        // The hand starts away from its goal, its joints at zero; or at the goal itself.
        let goal_root = settled * goal.root_in_object;
        let at_goal =
            self.params.start_at_goal > 0.0 && self.rng.random_bool(f64::from(self.params.start_at_goal));
        let (start_root, start_joints, clearance) = if at_goal {
            (goal_root, goal.joints.as_slice(), 0.0)
        } else {
            let away =
                self.params.approach.direction(&goal_root.translation.vector, &settled.translation.vector);
            let (near, far) = (self.params.near_clearance, self.params.hand_clearance);
            let clearance = match (&self.params.curriculum, start_limit) {
                (Some(c), Some(limit)) => c.draw(near.unwrap_or(0.0), limit, &mut self.rng),
                _ => near.map_or(far, |near| self.rng.random_range(near..=far)),
            };
            let start = goal_root.translation.vector + clearance * away;
            (Isometry3::from_parts(start.into(), goal_root.rotation), zeros.as_slice(), clearance)
        };
        world.place(&settled, &start_root, start_joints).map_err(sim_error)?;
        world.state(&mut self.state);
        self.world = Some(world);
        self.hand.link_poses(&goal.root_in_object, &goal.joints, &mut self.scratch.poses);
        let goal_links = self.scratch.poses.iter().map(|p| Point3::from(p.translation.vector)).collect();
        let yaw = if self.params.canonicalize {
            YawFrame::new(&self.state.object, &(self.state.object * goal.root_in_object))
        } else {
            YawFrame::identity()
        };
        // The previous action of the first step is the one that holds the hand as placed (root
        // still, fingers at their start angles): what smoothing blends the first action with.
        let mut hold = vec![0.0; self.hand.action_len()];
        self.params.finger_actions.actions(&self.hand, start_joints, &goal.joints, clearance, &mut hold[6..]);
        let origin = EpisodeOrigin {
            stream: self.stream,
            rng_word_pos,
            episode: self.resets,
            object_index: index,
            start_limit,
        };
        self.resets += 1;
        self.episode = Episode {
            origin,
            object: Some(object),
            step: 0,
            target: start + Vector3::new(0.0, 0.0, self.params.lift_height),
            goal: Some(goal),
            goal_links,
            yaw,
            stats: EpisodeStats {
                started_at_goal: at_goal,
                start_clearance: clearance,
                object_index: u32::try_from(index).unwrap_or(u32::MAX),
                ..EpisodeStats::default()
            },
            prev_action: hold,
            prev_tips: Vec::new(),
            tip_vel: Vec::new(),
        };
        self.refresh_tips(true);
        Ok(())
    }

    /// One control step with `action` (one value per actuator, in [−1, 1], canonical frame).
    /// Bad values are replaced or clamped and counted. At the time limit the outcome carries
    /// the episode's statistics; call [`GraspEnv::reset`] before the next step.
    pub fn step(&mut self, action: &[f32]) -> Result<StepOutcome, EnvError> {
        let hand = Arc::clone(&self.hand);
        if action.len() != hand.action_len() {
            return Err(EnvError::ActionLength { expected: hand.action_len(), got: action.len() });
        }
        let Some(world) = self.world.as_mut() else { return Err(EnvError::NotReset) };
        let yaw = self.episode.yaw;
        let alpha = self.params.action_smoothing;
        for ((dst, &a), &prev) in self.scratch.action.iter_mut().zip(action).zip(&self.episode.prev_action) {
            let a = if !a.is_finite() {
                self.counters.non_finite_actions += 1;
                0.0
            } else if a.abs() > 1.0 {
                self.counters.clamped_actions += 1;
                a.clamp(-1.0, 1.0)
            } else {
                a
            };
            *dst = if alpha < 1.0 { alpha * a + (1.0 - alpha) * prev } else { a };
        }
        let a = &self.scratch.action;
        let t = yaw.to_world(&Vector3::new(a[0], a[1], a[2]));
        let r = yaw.to_world(&Vector3::new(a[3], a[4], a[5]));
        // The root is welded to its target and not stopped by the table: keep the palm from
        // being driven down through it.
        let down_blocked = self.state.root.translation.z <= self.params.min_root_height && t.z < 0.0;
        let root = [t.x, t.y, if down_blocked { 0.0 } else { t.z }, r.x, r.y, r.z];
        let goal = self.episode.goal.as_ref().ok_or(EnvError::NotReset)?;
        let goal_root = self.state.object * goal.root_in_object;
        let root_to_goal = (self.state.root.translation.vector - goal_root.translation.vector).norm();
        self.params.finger_actions.targets(
            &hand,
            &a[6..],
            &goal.joints,
            root_to_goal,
            &mut self.scratch.fingers,
        );
        // Not `self.object()`: the world is borrowed.
        let object = self.episode.object.as_deref().ok_or(EnvError::NotReset)?;
        let failed = match world.step(&root, &self.scratch.fingers) {
            Ok(()) => false,
            Err(e) if e.is_step_failure() => {
                self.counters.sim_failures += 1;
                tracing::warn!(object = %object.id, error = %e, "the physics failed; ending the episode");
                true
            }
            Err(e) => {
                return Err(EnvError::Sim { object: object.id.clone(), source: e });
            }
        };
        world.state(&mut self.state);
        let joints = world.joint_violation();
        let stats = &mut self.episode.stats;
        stats.max_joint_separation = stats.max_joint_separation.max(joints.linear);
        stats.max_limit_excess = stats.max_limit_excess.max(joints.limit_excess);
        self.episode.prev_action.copy_from_slice(&self.scratch.action);
        self.refresh_tips(false);

        let terms = self.reward();
        let reward = terms.total();
        let ep = &mut self.episode;
        ep.step += 1;
        ep.stats.episode_return += reward;
        ep.stats.terms += terms;
        let distance = (Point3::from(self.state.object.translation.vector) - ep.target).norm();
        let ended = failed || ep.step >= self.params.episode_steps;
        let episode = ended.then(|| EpisodeStats {
            length: ep.step,
            success: !failed && distance < self.params.success_distance,
            final_distance: distance,
            sim_failure: failed,
            ..ep.stats
        });
        Ok(StepOutcome { reward, terms, truncated: ended, episode })
    }

    /// Writes the current observation (length [`HandSetup::layout`]`.len()`) into `out`; the
    /// object's cloud is [`GraspEnv::object`]'s.
    pub fn observe(&mut self, out: &mut [f32]) {
        let layout = &self.hand.layout;
        debug_assert_eq!(out.len(), layout.len());
        let yaw = self.episode.yaw;
        let s = &self.state;
        let mut put = |field: ObsField, values: &mut dyn Iterator<Item = f32>| {
            for (o, v) in out[layout.range(field)].iter_mut().zip(values) {
                *o = v;
            }
        };
        put(ObsField::JointPos, &mut s.joints.iter().copied());
        put(ObsField::JointVel, &mut s.joint_vel.iter().copied());
        // Root efforts are world-frame vectors: canonicalise them like every world quantity;
        // of the joints, the actuated ones (the coupled J0 have no motor of their own).
        let e = &mut self.scratch.efforts;
        if let Some(world) = &self.world {
            world.joint_efforts(e);
        }
        let (f, m) =
            (yaw.vector(&Vector3::new(e[0], e[1], e[2])), yaw.vector(&Vector3::new(e[3], e[4], e[5])));
        let fingers = self.hand.actuation.finger_joints().iter().map(|&j| e[6 + j]);
        let mut dof_force = [f.x, f.y, f.z, m.x, m.y, m.z].into_iter().chain(fingers);
        put(ObsField::DofForce, &mut dof_force);
        let tips = &self.episode.prev_tips;
        put(ObsField::FingertipPos, &mut tips.iter().flat_map(|p| xyz(&yaw.vector(&p.translation.vector))));
        put(ObsField::FingertipRot, &mut tips.iter().flat_map(|p| quat(&yaw.pose(p).rotation)));
        put(
            ObsField::FingertipLinVel,
            &mut self.episode.tip_vel.iter().flat_map(|(v, _)| xyz(&yaw.vector(v))),
        );
        put(
            ObsField::FingertipAngVel,
            &mut self.episode.tip_vel.iter().flat_map(|(_, w)| xyz(&yaw.vector(w))),
        );
        // Contact force on each distal link; its torque taken about the link origin as if it
        // acted at the fingertip (the pad is where fingertips touch).
        let wrenches = &mut self.scratch.wrenches;
        wrenches.clear();
        wrenches.extend(self.hand.points.fingertips.iter().zip(tips).map(|(p, tip)| {
            let f = self.world.as_ref().map_or(Vector3::zeros(), |w| w.contact_force(p.link));
            let lever = tip.translation.vector - self.scratch.poses[p.link].translation.vector;
            (f, lever.cross(&f))
        }));
        put(ObsField::FingertipForce, &mut wrenches.iter().flat_map(|(f, _)| xyz(&yaw.vector(f))));
        put(ObsField::FingertipTorque, &mut wrenches.iter().flat_map(|(_, t)| xyz(&yaw.vector(t))));
        let root = yaw.pose(&s.root);
        put(ObsField::RootPos, &mut xyz(&root.translation.vector).into_iter());
        put(ObsField::RootRot, &mut matrix(&root.rotation).into_iter());
        put(ObsField::PrevAction, &mut self.episode.prev_action.iter().copied());
        let object = yaw.pose(&s.object);
        put(ObsField::ObjectPos, &mut xyz(&object.translation.vector).into_iter());
        put(ObsField::ObjectRot, &mut quat(&object.rotation).into_iter());
        put(ObsField::ObjectLinVel, &mut xyz(&yaw.vector(&s.object_linvel)).into_iter());
        put(ObsField::ObjectAngVel, &mut xyz(&yaw.vector(&s.object_angvel)).into_iter());
        if let Some(goal) = &self.episode.goal {
            put(ObsField::GoalRootPos, &mut xyz(&goal.root_in_object.translation.vector).into_iter());
            put(ObsField::GoalRootRot, &mut matrix(&goal.root_in_object.rotation).into_iter());
            put(ObsField::GoalJoints, &mut goal.joints.iter().copied());
        }
    }

    /// The environment's parameters.
    pub fn params(&self) -> &EnvParams {
        &self.params
    }

    /// The hand.
    pub fn hand(&self) -> &HandSetup {
        &self.hand
    }

    /// Where the current episode began.
    pub fn origin(&self) -> EpisodeOrigin {
        self.episode.origin
    }

    /// Makes the next [`GraspEnv::reset`] start the episode recorded as `origin` (same
    /// stream): it re-draws that episode's object, orientation, start and goal.
    pub fn rewind_to(&mut self, origin: &EpisodeOrigin) {
        self.rng.set_word_pos(origin.rng_word_pos);
        self.resets = origin.episode;
        if self.params.curriculum.is_some() {
            self.start_limit = origin.start_limit;
        }
    }

    /// Moves the start curriculum's frontier (m) for the following resets; ignored without
    /// a curriculum (`EnvParams::curriculum`). [`VecEnv`](super::VecEnv) calls it as its
    /// episodes succeed.
    pub fn set_start_limit(&mut self, limit: f32) {
        if self.params.curriculum.is_some() {
            self.start_limit = Some(limit.min(self.params.hand_clearance));
        }
    }

    /// The goal given with [`GraspEnv::set_goal`], if any.
    pub fn goal_override(&self) -> Option<&Goal> {
        self.goal_override.as_ref()
    }

    /// The current object (mesh, pieces, cloud). Panics before the first
    /// [`GraspEnv::reset`], which puts one on the table.
    pub fn object(&self) -> &PreparedObject {
        self.episode.object.as_deref().expect("an object is on the table once the environment is reset")
    }

    /// The simulator state after the last reset or step.
    pub fn state(&self) -> &SimState {
        &self.state
    }

    /// The current episode's goal.
    pub fn goal(&self) -> Option<&Goal> {
        self.episode.goal.as_ref()
    }

    /// Control steps taken in the current episode.
    pub fn episode_step(&self) -> u32 {
        self.episode.step
    }

    /// The current object's id.
    pub fn object_id(&self) -> &str {
        &self.object().id
    }

    /// Bad input absorbed so far.
    pub fn counters(&self) -> EnvCounters {
        self.counters
    }

    /// The world frame → canonical frame rotation of this episode.
    pub fn yaw_frame(&self) -> YawFrame {
        self.episode.yaw
    }

    /// The object's target position (world).
    pub fn target(&self) -> Point3<f32> {
        self.episode.target
    }

    /// Recomputes fingertip poses (and their velocities by finite difference).
    fn refresh_tips(&mut self, reset: bool) {
        let hand = &self.hand;
        hand.link_poses(&self.state.root, &self.state.joints, &mut self.scratch.poses);
        let dt = self.params.sim.control_dt();
        let ep = &mut self.episode;
        let n = hand.points.fingertips.len();
        if reset || ep.prev_tips.len() != n {
            ep.prev_tips = vec![Isometry3::identity(); n];
            ep.tip_vel = vec![(Vector3::zeros(), Vector3::zeros()); n];
        }
        self.scratch.tips.clear();
        for ((p, tip), vel) in hand.points.fingertips.iter().zip(&mut ep.prev_tips).zip(&mut ep.tip_vel) {
            let pose = self.scratch.poses[p.link];
            let now = Isometry3::from_parts(
                (pose * nalgebra::convert::<_, Point3<f32>>(p.pos)).coords.into(),
                pose.rotation,
            );
            *vel = if reset {
                (Vector3::zeros(), Vector3::zeros())
            } else {
                let v = (now.translation.vector - tip.translation.vector) / dt;
                let w = (now.rotation * tip.rotation.inverse()).scaled_axis() / dt;
                (v, w)
            };
            *tip = now;
            self.scratch.tips.push(Point3::from(now.translation.vector));
        }
    }

    fn reward(&mut self) -> RewardTerms {
        let s = &self.state;
        let to_object = s.object.inverse();
        self.scratch.links_in_object.clear();
        self.scratch
            .links_in_object
            .extend(self.scratch.poses.iter().map(|p| to_object * Point3::from(p.translation.vector)));
        let goal = self.episode.goal.as_ref().expect("reset sets a goal");
        let inputs = RewardInputs {
            joints: &s.joints,
            goal_joints: &goal.joints,
            root_in_object: to_object * s.root,
            goal_root_in_object: goal.root_in_object,
            links_in_object: &self.scratch.links_in_object,
            goal_links_in_object: &self.episode.goal_links,
            fingertips: &self.scratch.tips,
            object: Point3::from(s.object.translation.vector),
            target: self.episode.target,
            root_force_z: self.episode.prev_action[2],
        };
        reward_terms(&inputs, &self.params.reward)
    }
}

/// The horizontal direction across the object's narrower side (the minor axis of its
/// footprint), one of its two senses: the default grasp closes the hand along it.
fn grasp_heading(vertices: &[Point3<f32>], center: &Point3<f32>, flip: bool) -> Vector3<f32> {
    let n = vertices.len().max(1) as f32;
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for v in vertices {
        let d = v - center;
        (xx, xy, yy) = (xx + d.x * d.x / n, xy + d.x * d.y / n, yy + d.y * d.y / n);
    }
    let eig = nalgebra::Matrix2::new(xx, xy, xy, yy).symmetric_eigen();
    let minor = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
    let s = if flip { -1.0 } else { 1.0 };
    Vector3::new(s * minor.x, s * minor.y, 0.0)
}

/// `pose` turned by `yaw` about the vertical axis through `about`'s origin.
fn yawed(pose: &Isometry3<f32>, yaw: f32, about: &Isometry3<f32>) -> Isometry3<f32> {
    let c = Translation3::from(about.translation.vector);
    c * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * c.inverse() * pose
}

fn xyz(v: &Vector3<f32>) -> [f32; 3] {
    [v.x, v.y, v.z]
}

/// (w, x, y, z) with w ≥ 0, so one rotation has one encoding.
fn quat(q: &UnitQuaternion<f32>) -> [f32; 4] {
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.w, s * q.i, s * q.j, s * q.k]
}

/// Row-major rotation matrix.
fn matrix(q: &UnitQuaternion<f32>) -> [f32; 9] {
    let m = q.to_rotation_matrix();
    let m = m.matrix();
    [m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(1, 0)], m[(1, 1)], m[(1, 2)], m[(2, 0)], m[(2, 1)], m[(2, 2)]]
}
