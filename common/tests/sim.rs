//! The tabletop physics on real rapier worlds: settling, limits, the tendon coupling,
//! determinism, bad input, the read-back forces, and the scripted squeeze that lifts a box.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unidex_common::hand::{Actuation, HandModel, Kinematics};
use unidex_common::objects::{DecompositionCache, DecompositionParams, Mesh, bundled_set};
use unidex_common::sim::{JointViolation, SimError, SimParams, SimState, Tabletop, TopDownGrasp};

/// A bundled object's convex pieces and its extents along the mesh axes.
fn object(id: &str) -> (Vec<Mesh>, Vector3<f32>) {
    let entry = bundled_set().get(id).unwrap().clone();
    let cache = DecompositionCache::new(std::env::temp_dir().join("unidex-sim-test-cache"));
    let pieces = entry.convex_pieces(&DecompositionParams::default(), &cache).unwrap();
    let (lo, hi) = entry
        .scaled_mesh()
        .unwrap()
        .vertices
        .iter()
        .fold((Vector3::repeat(f32::MAX), Vector3::repeat(f32::MIN)), |(lo, hi), p| {
            (lo.inf(&p.coords), hi.sup(&p.coords))
        });
    (pieces, hi - lo)
}

fn cube(half: f32) -> Mesh {
    let corners: Vec<_> = (0..8)
        .map(|i| Point3::new([-half, half][i & 1], [-half, half][(i >> 1) & 1], [-half, half][(i >> 2) & 1]))
        .collect();
    Mesh::hull_of(&corners).unwrap()
}

/// A hand high above the table, out of everything's way.
fn far() -> Isometry3<f32> {
    Isometry3::translation(0.5, 0.5, 0.6)
}

fn state(world: &Tabletop) -> SimState {
    let mut s = SimState::default();
    world.state(&mut s);
    s
}

#[test]
fn a_dropped_object_settles_on_the_table_and_stays() {
    let hand = HandModel::shadow_hand();
    let (pieces, extents) = object("box-000-s0.08");
    let mut world = Tabletop::new(&hand, &pieces, &SimParams::default()).unwrap();
    let tilted = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.4);
    let drop = Isometry3::from_parts(Translation3::new(0.0, 0.0, extents.norm() / 2.0 + 0.05), tilted);
    world.place(&drop, &far(), &vec![0.0; hand.dof()]).unwrap();
    let steps = world.settle(1200).unwrap();
    assert!(steps < 1200, "the box did not come to rest");
    let rest = state(&world).object;
    assert!(
        rest.translation.z > 0.02 && rest.translation.z < extents.max(),
        "resting at z = {}",
        rest.translation.z
    );
    let fingers = vec![0.0; world.finger_count()];
    for _ in 0..120 {
        world.step(&[0.0; 6], &fingers).unwrap();
    }
    let after = state(&world).object;
    let drift = (after.translation.vector - rest.translation.vector).norm();
    assert!(drift < 1e-3, "drifted {drift} m in 2 s");
    assert!(after.rotation.angle_to(&rest.rotation) < 1e-2);
}

/// A can put on its cap stays standing, and a flat disc dropped tipped on its rim falls flat and
/// rests on the table: every contact of a cap (a 48-sided face) comes from corners spread
/// around it (`sim::hull`). With the first four corners only, as parry's hulls give them, the
/// can tipped over and the disc sank through the table.
#[test]
fn cylinders_rest_on_their_caps() {
    let hand = HandModel::shadow_hand();
    for (id, lying_on) in [("cylinder-002-s0.06", "the cap it was put on"), ("cylinder-003-s0.06", "a cap")] {
        let (pieces, extents) = object(id);
        let mut world = Tabletop::new(&hand, &pieces, &SimParams::default()).unwrap();
        let (rotation, height) = match id {
            // Upright, the cap 5 mm above the table.
            "cylinder-002-s0.06" => (UnitQuaternion::identity(), extents.z / 2.0 + 0.005),
            // On its rim, tipped 0.3 rad from standing on it (balanced it would stay).
            _ => (
                UnitQuaternion::from_euler_angles(std::f32::consts::FRAC_PI_2 - 0.3, 0.0, 0.0),
                extents.x / 2.0 + 0.005,
            ),
        };
        world
            .place(
                &Isometry3::from_parts(Translation3::new(0.0, 0.0, height), rotation),
                &far(),
                &vec![0.0; hand.dof()],
            )
            .unwrap();
        world.settle(600).unwrap();
        let rest = state(&world).object;
        let axis = rest.rotation * Vector3::z();
        assert!(axis.z.abs() > 0.999, "{id} is not on {lying_on}: axis {axis:?}");
        let centre = rest.translation.z;
        assert!(
            (centre - extents.z / 2.0).abs() < 2e-3,
            "{id} rests at z = {centre}, half its height is {}",
            extents.z / 2.0
        );
        // A disc falling from its rim onto its cap moves by about its radius.
        assert!(rest.translation.vector.xy().norm() < 0.1, "{id} slid to {:?}", rest.translation.vector);
    }
}

#[test]
fn joint_limits_hold_under_targets_beyond_the_range() {
    let hand = HandModel::shadow_hand();
    let actuation = Actuation::new(&hand);
    let mut world = Tabletop::new(&hand, &[cube(0.02)], &SimParams::default()).unwrap();
    world.place(&Isometry3::translation(0.0, 0.0, 0.02), &far(), &vec![0.0; hand.dof()]).unwrap();
    for beyond in [1.0, -1.0] {
        let targets: Vec<f32> = actuation
            .finger_joints()
            .iter()
            .map(|&j| {
                let joint = &hand.joints[j];
                (if beyond > 0.0 { joint.upper + 1.0 } else { joint.lower - 1.0 }) as f32
            })
            .collect();
        for _ in 0..60 {
            world.step(&[0.0; 6], &targets).unwrap();
        }
        let s = state(&world);
        for (joint, &q) in hand.joints.iter().zip(&s.joints) {
            let (lo, hi) = (joint.lower as f32, joint.upper as f32);
            assert!(q > lo - 0.03 && q < hi + 0.03, "{} = {q} outside [{lo}, {hi}]", joint.name);
        }
        // Pressed against the limit in the commanded direction (the little finger: the others
        // meet the thumb when all close).
        let lf2 = hand.joint_index("LFJ2").unwrap();
        let expected = if beyond > 0.0 { hand.joints[lf2].upper } else { hand.joints[lf2].lower } as f32;
        assert!((s.joints[lf2] - expected).abs() < 0.05, "LFJ2 = {}, joints {:?}", s.joints[lf2], s.joints);
    }
    assert_eq!(world.rejected_inputs().out_of_range, 2 * 60 * 18);
    assert_eq!(world.rejected_inputs().non_finite, 0);
}

#[test]
fn the_distal_joints_follow_j1_through_the_coupling() {
    let hand = HandModel::shadow_hand();
    let actuation = Actuation::new(&hand);
    let mut world = Tabletop::new(&hand, &[cube(0.02)], &SimParams::default()).unwrap();
    world.place(&Isometry3::translation(0.0, 0.0, 0.02), &far(), &vec![0.0; hand.dof()]).unwrap();
    for j1 in [0.4, 0.9, 1.5] {
        let targets: Vec<f32> = actuation
            .finger_joints()
            .iter()
            .map(|&j| {
                if hand.joints[j].name.ends_with("J1") && !hand.joints[j].name.starts_with("TH") {
                    j1
                } else {
                    0.0
                }
            })
            .collect();
        for _ in 0..90 {
            world.step(&[0.0; 6], &targets).unwrap();
        }
        let s = state(&world);
        for finger in ["FF", "MF", "RF", "LF"] {
            let q1 = s.joints[hand.joint_index(&format!("{finger}J1")).unwrap()];
            let q0 = s.joints[hand.joint_index(&format!("{finger}J0")).unwrap()];
            let expected = (1.14 * q1).clamp(0.0, 1.571);
            assert!((q1 - j1).abs() < 0.05, "{finger}J1 = {q1}, target {j1}");
            assert!((q0 - expected).abs() < 0.05, "{finger}J0 = {q0}, 1.14·J1 clamped = {expected}");
        }
    }
}

/// Two worlds fed the same calls, compared bit for bit after every step.
#[test]
fn same_calls_give_bit_identical_trajectories() {
    let hand = HandModel::shadow_hand();
    let (pieces, extents) = object("box-002-s0.08");
    let make = || {
        let mut w = Tabletop::new(&hand, &pieces, &SimParams::default()).unwrap();
        let squeeze = TopDownGrasp::default();
        let root = squeeze.root_pose(&Point3::new(0.0, 0.0, extents.z / 2.0), extents.z);
        w.place(&Isometry3::translation(0.0, 0.0, extents.z / 2.0 + 0.001), &root, &vec![0.0; hand.dof()])
            .unwrap();
        w
    };
    let (mut a, mut b) = (make(), make());
    let rng = &mut ChaCha8Rng::seed_from_u64(7);
    let (mut sa, mut sb) = (SimState::default(), SimState::default());
    for step in 0..200 {
        let root: [f32; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let fingers: Vec<f32> = (0..a.finger_count()).map(|_| rng.random_range(-0.5..1.8)).collect();
        a.step(&root, &fingers).unwrap();
        b.step(&root, &fingers).unwrap();
        a.state(&mut sa);
        b.state(&mut sb);
        assert_eq!(sa.bits(), sb.bits(), "trajectories differ at step {step}");
    }
}

#[test]
fn non_finite_and_bad_inputs_are_contained_and_counted() {
    let hand = HandModel::shadow_hand();
    let mut world = Tabletop::new(&hand, &[cube(0.02)], &SimParams::default()).unwrap();
    world.place(&Isometry3::translation(0.0, 0.0, 0.02), &far(), &vec![0.0; hand.dof()]).unwrap();
    // Mid-range targets, but for two non-finite ones.
    let actuation = Actuation::new(&hand);
    let mut fingers: Vec<f32> = actuation
        .finger_joints()
        .iter()
        .map(|&j| ((hand.joints[j].lower + hand.joints[j].upper) / 2.0) as f32)
        .collect();
    fingers[0] = f32::NAN;
    fingers[5] = f32::INFINITY;
    let root = [f32::NAN, 0.0, f32::NEG_INFINITY, 0.0, 5.0, 0.0];
    for _ in 0..30 {
        world.step(&root, &fingers).unwrap();
    }
    let s = state(&world);
    assert!(s.is_finite());
    assert_eq!(world.rejected_inputs().non_finite, 30 * 4);
    assert_eq!(world.rejected_inputs().out_of_range, 30);
    // The NaN finger kept its previous target (0), the others took theirs.
    assert_eq!(world.joint_targets()[hand.joint_index("FFJ3").unwrap()], 0.0);
    assert_eq!(world.joint_targets()[hand.joint_index("FFJ2").unwrap()], fingers[1]);

    // Wrong sizes and non-finite placements are refused and change nothing.
    let before = s.bits();
    assert!(matches!(world.step(&[0.0; 6], &[0.0; 17]), Err(SimError::Shape { got: 17, .. })));
    assert!(matches!(world.place(&far(), &far(), &[0.0; 21]), Err(SimError::Shape { got: 21, .. })));
    let nan_pose = Isometry3::translation(f32::NAN, 0.0, 0.0);
    let err = world.place(&nan_pose, &far(), &vec![0.0; hand.dof()]).unwrap_err();
    assert!(matches!(err, SimError::NonFinitePlacement { what: "object pose" }), "{err}");
    assert_eq!(state(&world).bits(), before);
}

#[test]
fn degenerate_objects_and_parameters_are_refused() {
    let hand = HandModel::shadow_hand();
    let params = SimParams::default();
    assert!(matches!(Tabletop::new(&hand, &[], &params), Err(SimError::NoPieces)));
    let flat = Mesh::new(
        vec![Point3::origin(), Point3::new(0.01, 0.0, 0.0), Point3::new(0.02, 0.0, 0.0)],
        vec![[0, 1, 2]],
    );
    let err = Tabletop::new(&hand, &[cube(0.02), flat], &params).err().unwrap();
    assert!(matches!(err, SimError::DegeneratePiece { piece: 1, vertices: 3 }), "{err}");
    let bad = SimParams { control_hz: 0.0, ..SimParams::default() };
    assert!(Tabletop::new(&hand, &[cube(0.02)], &bad).err().unwrap().to_string().contains("control_hz"));
}

/// A cube resting on a tilted, upturned palm presses on it with exactly its weight (normal
/// and friction together), and the weld holds the hand up with the same force; a finger
/// sagging under its own weight is held by a motor torque equal to gravity's.
#[test]
fn read_back_forces_match_known_loads() {
    let hand = HandModel::shadow_hand();
    let half = 0.015;
    let params = SimParams::default();
    let mut world = Tabletop::new(&hand, &[cube(half)], &params).unwrap();
    let up = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.3),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f32::consts::FRAC_PI_2 + 0.3),
    );
    // On the palm's face, clear of the thumb and the little finger's metacarpal.
    let on_palm = up * Point3::new(0.0, -0.0111 - half - 0.001, 0.02);
    world.place(&Isometry3::from_parts(on_palm.into(), up.rotation), &up, &vec![0.0; hand.dof()]).unwrap();
    assert!(world.settle(600).unwrap() < 600);
    let weight = (2.0 * half).powi(3) * params.object_density * params.gravity;
    let on_palm = world.contact_force(0);
    assert!(
        (on_palm - Vector3::new(0.0, 0.0, -weight)).norm() < 0.05 * weight,
        "palm feels {on_palm:?}, weight {weight}"
    );
    let mut efforts = vec![0.0; 6 + hand.dof()];
    world.joint_efforts(&mut efforts);
    let lift = Vector3::new(efforts[0], efforts[1], efforts[2]);
    assert!(
        (lift - Vector3::new(0.0, 0.0, weight)).norm() < 0.05 * weight,
        "root pushes {lift:?}, weight {weight}"
    );

    let heavy = SimParams { hand_gravity_scale: 1.0, ..SimParams::default() };
    let mut world = Tabletop::new(&hand, &[cube(half)], &heavy).unwrap();
    let down = TopDownGrasp::default().root_pose(&Point3::new(0.5, 0.5, 0.5), 0.5);
    world.place(&Isometry3::translation(0.0, 0.0, half), &down, &vec![0.0; hand.dof()]).unwrap();
    for _ in 0..60 {
        world.step(&[0.0; 6], &vec![0.0; world.finger_count()]).unwrap();
    }
    world.joint_efforts(&mut efforts);
    let s = state(&world);
    let ff2 = hand.joint_index("FFJ2").unwrap();
    assert!(s.joints[ff2] > 0.005, "the finger should sag, FFJ2 = {}", s.joints[ff2]);
    // Gravity's torque about FFJ2 on the links it carries, from the model and the state.
    let mut poses = vec![Isometry3::identity(); hand.links.len()];
    Kinematics::<f32>::new(&hand).forward(&s.root, &s.joints, &mut poses).unwrap();
    let moved = hand.joints[ff2].link;
    let pivot = poses[moved].translation.vector;
    let axis = poses[moved].rotation * Vector3::new(1.0, 0.0, 0.0);
    let carried = |l: usize| std::iter::successors(Some(l), |&l| hand.links[l].parent).any(|a| a == moved);
    let gravity_torque: f32 = (0..hand.links.len())
        .filter(|&l| carried(l))
        .map(|l| {
            let com = poses[l] * Point3::from(hand.links[l].center_of_mass.coords.cast::<f32>());
            let weight = Vector3::new(0.0, 0.0, -(hand.links[l].mass as f32) * heavy.gravity);
            (com.coords - pivot).cross(&weight).dot(&axis)
        })
        .sum();
    assert!(
        (efforts[6 + ff2] + gravity_torque).abs() < 0.1 * gravity_torque.abs(),
        "FFJ2 effort {} vs gravity {gravity_torque}",
        efforts[6 + ff2]
    );
    let hand_weight: f64 = hand.links.iter().map(|l| l.mass).sum::<f64>() * f64::from(heavy.gravity);
    assert!(
        (efforts[2] - hand_weight as f32).abs() < 0.05 * hand_weight as f32,
        "root lifts {} vs {hand_weight}",
        efforts[2]
    );
}

/// The proof that the physics can grasp: palm down over `box-002` at scale 0.08 lying on its
/// largest face, fingers closed, root lifted: the box comes up with the hand.
/// The scripted top-down squeeze of a lying box (scale 0.08): close for 50 steps, lift for 40
/// at 4 mm a step (16 cm), then hold for a second. Returns how far the box rose, how far the
/// root rose above its target start, and the worst joint violation over the run.
fn top_down_squeeze(params: &SimParams) -> (f32, f32, JointViolation) {
    let hand = HandModel::shadow_hand();
    let (pieces, extents) = object("box-002-s0.08");
    // Lying: the smallest extent up, the middle one along the fingers (world x).
    let mut axes = [0, 1, 2];
    axes.sort_by(|&a, &b| extents[a].total_cmp(&extents[b]));
    let mut m = Matrix3::zeros();
    (m[(2, axes[0])], m[(0, axes[1])], m[(1, axes[2])]) = (1.0, 1.0, 1.0);
    if m.determinant() < 0.0 {
        m[(1, axes[2])] = -1.0;
    }
    let lying = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    let height = extents[axes[0]];
    let mut world = Tabletop::new(&hand, &pieces, params).unwrap();
    let rest = Isometry3::from_parts(Translation3::new(0.0, 0.0, height / 2.0 + 0.001), lying);
    world.place(&rest, &far(), &vec![0.0; hand.dof()]).unwrap();
    world.settle(600).unwrap();
    let start = state(&world).object;

    let squeeze = TopDownGrasp::default();
    let root = squeeze.root_pose(&Point3::from(start.translation.vector), start.translation.z + height / 2.0);
    world.place(&start, &root, &vec![0.0; hand.dof()]).unwrap();
    let closed = squeeze.closed_fingers(&Actuation::new(&hand)).unwrap();
    let mut worst = JointViolation::default();
    for k in 0..150 {
        let up = if (50..90).contains(&k) { 0.4 } else { 0.0 };
        world.step(&[0.0, 0.0, up, 0.0, 0.0, 0.0], &closed).unwrap();
        let v = world.joint_violation();
        worst.linear = worst.linear.max(v.linear);
        worst.limit_excess = worst.limit_excess.max(v.limit_excess);
    }
    let end = state(&world);
    (end.object.translation.z - start.translation.z, end.root.translation.z - root.translation.z, worst)
}

#[test]
fn the_top_down_squeeze_lifts_a_box() {
    let (lifted, root_rise, _) = top_down_squeeze(&SimParams::default());
    assert!(lifted > 0.05, "the box rose {lifted} m");
    assert!((root_rise - 0.16).abs() < 0.01);
}

#[test]
fn the_joint_tree_solve_keeps_a_squeezing_hand_together_and_inside_its_limits() {
    let tree = SimParams { joint_tree_solver: true, ..SimParams::default() };
    let (_, _, pgs) = top_down_squeeze(&SimParams::default());
    let (lifted, _, exact) = top_down_squeeze(&tree);
    // The control: rapier's Gauss–Seidel alone lets the squeezing fingers come apart.
    assert!(pgs.linear > 1e-3 || pgs.limit_excess > 0.05, "the control no longer fails: {pgs:?}");
    assert!(exact.linear <= 1e-3, "finger joints came {} m apart", exact.linear);
    assert!(exact.limit_excess <= 0.05, "a finger joint went {} rad past its limit", exact.limit_excess);
    assert!(lifted > 0.05, "the box rose {lifted} m");
}
