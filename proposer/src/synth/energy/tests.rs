//! Each term's gradient against central differences of the term, the others weighted zero,
//! on a scene where that term is active.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unidex_common::objects::Category;

use super::*;
use crate::synth::init::{InitParams, Initializer};
use crate::synth::test_support::{bundled_at, bundled_ball, cuboid_object, random_state, tangent_basis};

/// Weights that keep only the term `pick` selects.
fn only(pick: fn(&mut EnergyWeights) -> &mut f64) -> EnergyWeights {
    let mut w = EnergyWeights { fc: 0.0, dis: 0.0, pen: 0.0, tpen: 0.0, joints: 0.0, spen: 0.0, hpen: 0.0 };
    *pick(&mut w) = 1.0;
    w
}

/// Checks the analytic gradient of one term against central differences of its value, and
/// returns the term's value.
#[allow(clippy::too_many_arguments)] // a test helper: every argument is one knob of the check
fn check_gradient(
    hand: &SynthHand,
    object: &SceneObject,
    weights: EnergyWeights,
    term: fn(&EnergyTerms) -> f64,
    state: &HandState,
    contacts: &[usize],
    eps: f64,
    rel_tol: f64,
) -> f64 {
    let energy = Energy::new(hand, object, weights);
    let ws = &mut Workspace::new(hand);
    let dof = hand.chain().dof();
    let mut grad = Tangent::zeros(dof);
    let value = term(&energy.evaluate(state, contacts, ws, Some(&mut grad)).unwrap());
    let at = |k: usize, d: f64, ws: &mut Workspace| {
        let mut s = state.clone();
        s.retract(&tangent_basis(dof, k, d));
        term(&energy.evaluate(&s, contacts, ws, None).unwrap())
    };
    let scale = grad.iter().map(f64::abs).fold(0.0, f64::max);
    assert!(scale > 0.0, "the term has no gradient here (value {value})");
    for (k, analytic) in grad.iter().enumerate() {
        let numeric = (at(k, eps, ws) - at(k, -eps, ws)) / (2.0 * eps);
        assert!(
            (numeric - analytic).abs() <= rel_tol * scale,
            "component {k}: numeric {numeric} vs analytic {analytic} (largest component {scale})"
        );
    }
    value
}

/// The palm facing down (−y of the palm frame to −z) with its origin at `at`.
fn palm_down(at: Vector3<f64>, joints: Vec<f64>) -> HandState {
    HandState {
        translation: at,
        rotation: UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        joints,
    }
}

/// A wide box whose top face (z = 0.1) lies under the whole hand, so every contact projects
/// into that face and its normal is +z whatever small move the hand makes: the gradient at
/// fixed normals is then the exact gradient.
fn under_a_wide_box() -> (SynthHand, SceneObject, HandState, Vec<usize>) {
    let hand = SynthHand::shadow_hand().unwrap();
    let object = cuboid_object(
        [0.2, 0.2, 0.05],
        Isometry3::from_parts(Translation3::new(0.0, -0.09, 0.05), UnitQuaternion::identity()),
    );
    let init = Initializer::new(&hand, InitParams::default()).unwrap();
    let open = init.sample(&object, &mut ChaCha8Rng::seed_from_u64(0)).joints;
    let state = palm_down(Vector3::new(0.01, 0.0, 0.2), open);
    // Palm, proximal, distal and thumb-tip contacts.
    let n = hand.contact_pool().len();
    (hand, object, state, vec![3, 40, 100, n - 1])
}

#[test]
fn force_closure_gradient() {
    let (hand, object, state, contacts) = under_a_wide_box();
    let fc = check_gradient(&hand, &object, only(|w| &mut w.fc), |t| t.fc, &state, &contacts, 1e-5, 1e-4);
    // Four parallel normals: the net force alone is ‖4 ẑ‖² = 16.
    assert!(fc > 16.0, "{fc}");
}

/// On a ball the contact normals exert no torque, so E_fc's whole gradient comes through the
/// normals turning as the contacts slide (the shading normals of [`SceneObject::contact`]).
/// The mesh is queried in f32, hence the looser tolerance.
#[test]
fn force_closure_gradient_on_a_ball() {
    let hand = SynthHand::shadow_hand().unwrap();
    let object = bundled_ball(0.06);
    let init = Initializer::new(&hand, InitParams::default()).unwrap();
    let rng = &mut ChaCha8Rng::seed_from_u64(3);
    let n = hand.contact_pool().len();
    for _ in 0..3 {
        let state = init.sample(&object, rng);
        let contacts: Vec<usize> = (0..4).map(|_| rand::Rng::random_range(rng, 0..n)).collect();
        let fc = check_gradient(&hand, &object, only(|w| &mut w.fc), |t| t.fc, &state, &contacts, 1e-6, 5e-3);
        assert!(fc > 0.0);
    }
}

#[test]
fn contact_distance_gradient() {
    let hand = SynthHand::shadow_hand().unwrap();
    // A small box: contacts project onto faces, edges and corners, whose normals vary.
    let object = cuboid_object(
        [0.03, 0.04, 0.05],
        Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.05), UnitQuaternion::identity()),
    );
    let init = Initializer::new(&hand, InitParams::default()).unwrap();
    let rng = &mut ChaCha8Rng::seed_from_u64(5);
    let n = hand.contact_pool().len();
    for _ in 0..3 {
        let state = init.sample(&object, rng);
        let contacts =
            vec![rand::Rng::random_range(rng, 0..n); 1].into_iter().chain([7, 77, n - 2]).collect::<Vec<_>>();
        let dis =
            check_gradient(&hand, &object, only(|w| &mut w.dis), |t| t.dis, &state, &contacts, 1e-5, 1e-3);
        assert!(dis > 0.0);
    }
}

/// The hand's index fingertip sunk 1 cm into a small box.
fn finger_in_box(hand: &SynthHand) -> (SceneObject, HandState) {
    let mut state = palm_down(Vector3::new(0.0, 0.0, 0.3), vec![0.0; hand.chain().dof()]);
    state.joints[hand.model().joint_index("FFJ1").unwrap()] = 0.3;
    let mut poses = vec![Isometry3::identity(); hand.chain().link_count()];
    hand.chain().forward(&state, &mut poses).unwrap();
    let tip = hand.model().link_index("ffdistal").unwrap();
    let tip = poses[tip] * nalgebra::Point3::new(0.0, 0.0, 0.02);
    let object = cuboid_object(
        [0.02, 0.02, 0.02],
        Isometry3::from_parts(Translation3::new(tip.x, tip.y, tip.z - 0.01), UnitQuaternion::identity()),
    );
    (object, state)
}

#[test]
fn penetration_gradient() {
    let hand = SynthHand::shadow_hand().unwrap();
    let (object, state) = finger_in_box(&hand);
    let pen = check_gradient(&hand, &object, only(|w| &mut w.pen), |t| t.pen, &state, &[0], 1e-5, 2e-2);
    assert!(pen > 0.0);
}

#[test]
fn penetration_is_zero_far_away_and_positive_inside() {
    let hand = SynthHand::shadow_hand().unwrap();
    let (object, inside) = finger_in_box(&hand);
    let energy = Energy::new(&hand, &object, EnergyWeights::default());
    let ws = &mut Workspace::new(&hand);
    let pen_inside = energy.evaluate(&inside, &[0], ws, None).unwrap().pen;
    let mut far = inside.clone();
    far.translation.z += 0.5;
    let pen_far = energy.evaluate(&far, &[0], ws, None).unwrap().pen;
    assert_eq!(pen_far, 0.0);
    // A 1 cm deep tip in a 4 cm box: a few dozen of the 2048 points, millimetres deep.
    assert!(pen_inside > 1e-3, "{pen_inside}");
}

#[test]
fn hand_penetration_gradient() {
    let hand = SynthHand::shadow_hand().unwrap();
    let (object, state) = finger_in_box(&hand);
    let hpen = check_gradient(&hand, &object, only(|w| &mut w.hpen), |t| t.hpen, &state, &[0], 1e-5, 2e-2);
    assert!(hpen > 0.0);
}

/// The index finger pushed through a ball, its tip at the centre: the object's points inside
/// the finger lie all around it, and E_pen's pulls nearly cancel, while E_hpen measures the
/// finger the whole way in and its gradient steps take it out.
#[test]
fn a_finger_through_a_ball_is_pushed_out() {
    let hand = SynthHand::shadow_hand().unwrap();
    let state = palm_down(Vector3::new(0.0, 0.0, 0.3), vec![0.0; hand.chain().dof()]);
    let mut poses = vec![Isometry3::identity(); hand.chain().link_count()];
    hand.chain().forward(&state, &mut poses).unwrap();
    let tip = poses[hand.model().link_index("ffdistal").unwrap()] * nalgebra::Point3::new(0.0, 0.0, 0.02);
    let ball = bundled_at(Category::Sphere, 0.03, tip);
    let ws = &mut Workspace::new(&hand);
    let energy = Energy::new(&hand, &ball, only(|w| &mut w.hpen));
    let depth = |s: &HandState, ws: &mut Workspace| energy.evaluate(s, &[0], ws, None).unwrap().hpen;
    let start = depth(&state, ws);
    // Several finger balls, the deepest 3 cm in.
    assert!(start > 0.05, "{start}");
    let mut s = state.clone();
    let mut grad = Tangent::zeros(hand.chain().dof());
    for _ in 0..50 {
        energy.evaluate(&s, &[0], ws, Some(&mut grad)).unwrap();
        let mut step = grad.clone();
        step.iter_mut().for_each(|g| *g *= -1e-3);
        s.retract(&step);
    }
    let end = depth(&s, ws);
    assert!(end < 0.2 * start, "{start} → {end}");
}

#[test]
fn table_penetration_gradient() {
    let hand = SynthHand::shadow_hand().unwrap();
    let object = cuboid_object(
        [0.03, 0.03, 0.03],
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.03), UnitQuaternion::identity()),
    );
    let rng = &mut ChaCha8Rng::seed_from_u64(11);
    for _ in 0..3 {
        let mut state = random_state(hand.model(), rng);
        state.translation.z = 0.02;
        let tpen =
            check_gradient(&hand, &object, only(|w| &mut w.tpen), |t| t.tpen, &state, &[0], 1e-6, 1e-5);
        assert!(tpen > 0.0);
    }
}

#[test]
fn joint_limit_gradient() {
    let hand = SynthHand::shadow_hand().unwrap();
    let object = cuboid_object(
        [0.03, 0.03, 0.03],
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.03), UnitQuaternion::identity()),
    );
    let mut state = random_state(hand.model(), &mut ChaCha8Rng::seed_from_u64(2));
    let (lower, upper) = (&hand.model().joints[1].lower, &hand.model().joints[5].upper);
    state.joints[1] = lower - 0.2;
    state.joints[5] = upper + 0.3;
    let joints =
        check_gradient(&hand, &object, only(|w| &mut w.joints), |t| t.joints, &state, &[0], 1e-6, 1e-6);
    assert!((joints - 0.5).abs() < 1e-12, "{joints}");
}

#[test]
fn self_penetration_gradient() {
    let hand = SynthHand::shadow_hand().unwrap();
    let object = cuboid_object(
        [0.03, 0.03, 0.03],
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.03), UnitQuaternion::identity()),
    );
    let mut state = palm_down(Vector3::new(0.0, 0.0, 0.3), vec![0.0; hand.chain().dof()]);
    // The first and middle fingers turned into each other.
    state.joints[hand.model().joint_index("FFJ3").unwrap()] = -0.34;
    state.joints[hand.model().joint_index("MFJ3").unwrap()] = 0.34;
    state.joints[hand.model().joint_index("MFJ1").unwrap()] = 0.4;
    let spen = check_gradient(&hand, &object, only(|w| &mut w.spen), |t| t.spen, &state, &[0], 1e-6, 1e-5);
    assert!(spen > 0.0);
}

#[test]
fn weights_default_as_documented() {
    let w = EnergyWeights::default();
    assert_eq!(
        (w.fc, w.dis, w.pen, w.tpen, w.joints, w.spen, w.hpen),
        (1.0, 100.0, 100.0, 40.0, 1.0, 10.0, 0.0)
    );
    let back: EnergyWeights = serde_json::from_str(r#"{"pen": 50}"#).unwrap();
    assert_eq!(back, EnergyWeights { pen: 50.0, ..w });
    let t = EnergyTerms { fc: 1.0, dis: 1.0, pen: 1.0, tpen: 1.0, joints: 1.0, spen: 1.0, hpen: 1.0 };
    assert_eq!(t.total(&EnergyWeights { hpen: 100.0, ..EnergyWeights::default() }), 352.0);
}

#[test]
fn bad_contacts_are_refused() {
    let hand = SynthHand::shadow_hand().unwrap();
    let object = cuboid_object([0.03, 0.03, 0.03], Isometry3::identity());
    let energy = Energy::new(&hand, &object, EnergyWeights::default());
    let state = random_state(hand.model(), &mut ChaCha8Rng::seed_from_u64(0));
    let err = energy.evaluate(&state, &[0, 9999], &mut Workspace::new(&hand), None).unwrap_err();
    assert!(err.to_string().contains("9999"), "{err}");
}
