//! Validation of hand-made grasps of a box: an enveloping grasp holds, a penetrating one and an
//! open hand do not.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::synth::energy::{Energy, EnergyWeights, Workspace};
use crate::synth::test_support::prepared_box;

/// Half extents of the grasped box (palm frame x, y, z): 5 × 2.4 × 6 cm, thin enough in y for
/// the fingers to hook over it.
const HALF: [f32; 3] = [0.025, 0.012, 0.03];

/// Height of the hand's root above the table top: the hand, fingers up, clear of it.
const LIFT: f64 = 0.2;

/// The palm frame, raised by [`LIFT`], is the world here: the box against the palm (whose face
/// is y = −0.0111), its top 1.2 cm below the knuckles and clear of the thumb's base
/// (x > 0.021).
fn box_against_the_palm() -> (SceneObject, unidex_common::objects::PreparedObject) {
    let prepared = prepared_box(HALF);
    let pose = Isometry3::from_parts(
        Translation3::new(-0.005, -0.0113 - f64::from(HALF[1]), LIFT + 0.083 - f64::from(HALF[2])),
        UnitQuaternion::identity(),
    );
    (SceneObject::from_prepared(&prepared, pose).unwrap(), prepared)
}

/// The hand's root at the palm frame's origin, raised by [`LIFT`], with `joints`.
fn at_the_palm(joints: Vec<f64>) -> HandState {
    HandState { translation: Vector3::z() * LIFT, rotation: UnitQuaternion::identity(), joints }
}

/// Closes `joint` of `state` in 0.01 rad steps (coupling after each) while the object stays
/// less than `depth` inside the hand; returns whether it stopped on the object.
fn close(
    validator: &Validator<'_>,
    object: &SceneObject,
    state: &mut HandState,
    joint: usize,
    depth: f32,
) -> bool {
    let coupling = validator.hand.coupling();
    let limit = validator.hand.model().joints[joint].upper;
    while state.joints[joint] < limit {
        let mut next = state.clone();
        next.joints[joint] = (next.joints[joint] + 0.01).min(limit);
        coupling.apply(&mut next.joints).unwrap();
        if validator.penetration(object, &next).unwrap() > depth {
            return true;
        }
        *state = next;
    }
    false
}

/// The enveloping grasp: palm on the box's near face, each finger hooked (middle and distal
/// bent) and swung over the top until it touches the far face; the thumb closed onto the side.
fn enveloping(validator: &Validator<'_>, object: &SceneObject) -> HandState {
    let model = validator.hand.model();
    let j = |name: &str| model.joint_index(name).unwrap();
    let mut state = at_the_palm(vec![0.0; model.dof()]);
    for finger in ["FF", "MF", "RF", "LF"] {
        state.joints[j(&format!("{finger}J1"))] = 1.2;
    }
    state.joints[j("THJ4")] = 1.0;
    validator.hand.coupling().apply(&mut state.joints).unwrap();
    assert_eq!(validator.penetration(object, &state).unwrap(), 0.0, "the open hook already touches");
    let touched: Vec<bool> = ["MFJ2", "RFJ2", "LFJ2", "THJ3"]
        .iter()
        .map(|name| close(validator, object, &mut state, j(name), 0.0004))
        .collect();
    assert!(touched[..3].iter().all(|&t| t), "fingers that reach nothing: {touched:?}");
    state
}

/// The lowest E_fc over random choices of 4 contacts among the candidates within 2 mm of the
/// object (E_dis of the choice small as well).
fn best_force_closure(hand: &SynthHand, object: &SceneObject, state: &HandState) -> (f64, f64) {
    let energy = Energy::new(hand, object, EnergyWeights::default());
    let ws = &mut Workspace::new(hand);
    let mut poses = vec![Isometry3::identity(); hand.chain().link_count()];
    hand.chain().forward(state, &mut poses).unwrap();
    let near: Vec<usize> = (0..hand.contact_pool().len())
        .filter(|&i| {
            let p = hand.contact_pool()[i];
            object.signed_distance(&(poses[p.link] * p.pos)).distance.abs() < 0.002
        })
        .collect();
    assert!(near.len() >= 4, "only {} candidates touch", near.len());
    let rng = &mut ChaCha8Rng::seed_from_u64(0);
    (0..2000)
        .map(|_| {
            let contacts: Vec<usize> = near.choose_multiple(rng, 4).copied().collect();
            let terms = energy.evaluate(state, &contacts, ws, None).unwrap();
            (terms.fc, terms.dis)
        })
        .fold((f64::INFINITY, 0.0), |best, t| if t.0 < best.0 { t } else { best })
}

/// The enveloping grasp still touches the box after all six runs and keeps it within 2 cm,
/// does not go 1 mm into it, and has contacts whose normals nearly cancel (low E_fc).
#[test]
fn an_enveloping_grasp_of_a_box_passes() {
    let hand = SynthHand::shadow_hand().unwrap();
    let validator = Validator::new(&hand, ValidateParams::default()).unwrap();
    let (object, prepared) = box_against_the_palm();
    let grasp = enveloping(&validator, &object);
    let verdict = validator.validate(&object, &prepared.pieces, &grasp).unwrap();
    assert!(verdict.passed && verdict.held, "{verdict:?}");
    assert!(verdict.penetration <= 0.001 && verdict.table_penetration == 0.0);
    let (fc, dis) = best_force_closure(&hand, &object, &grasp);
    // Four parallel normals would give 16; an initial grasp's typically several.
    assert!(fc < 0.5 && dis < 0.008, "E_fc {fc}, E_dis {dis}");
}

/// The same grasp pushed 5 mm into the box fails on penetration; the hand opened flat next to
/// the box touches nothing and lets it fall away in every direction but the one into the palm.
#[test]
fn a_penetrating_grasp_and_an_open_hand_fail() {
    let hand = SynthHand::shadow_hand().unwrap();
    let validator = Validator::new(&hand, ValidateParams::default()).unwrap();
    let (object, prepared) = box_against_the_palm();
    let mut deep = enveloping(&validator, &object);
    deep.translation.y -= 0.005;
    let verdict = validator.validate(&object, &prepared.pieces, &deep).unwrap();
    assert!(!verdict.passed && verdict.penetration > 0.003, "{verdict:?}");

    let open = at_the_palm(vec![0.0; hand.model().dof()]);
    assert_eq!(
        validator.squeeze_targets(&object, &open).unwrap(),
        open.joints,
        "nothing touches, nothing closes"
    );
    let verdict = validator.validate(&object, &prepared.pieces, &open).unwrap();
    assert!(!verdict.passed && !verdict.held, "{verdict:?}");
    let fell = verdict.touching.iter().filter(|&&t| !t).count();
    assert!(fell >= 5, "{verdict:?}");
    assert!(verdict.displacements.iter().filter(|&&d| d > 0.1).count() >= 5, "{verdict:?}");
}

/// The enveloping grasp lowered, box and all, until the hand reaches 2 cm below the table top
/// holds as before (the worlds have no table) and fails: no hand takes it on the table.
#[test]
fn a_grasp_through_the_table_fails() {
    let hand = SynthHand::shadow_hand().unwrap();
    let validator = Validator::new(&hand, ValidateParams::default()).unwrap();
    let (object, prepared) = box_against_the_palm();
    let grasp = enveloping(&validator, &object);
    let above = validator.validate(&object, &prepared.pieces, &grasp).unwrap();
    // The hand's lowest point: its depth below a plane 1 m up, less 1 m.
    let poses = validator.link_poses(&grasp).unwrap();
    let lowest = 1.0 - f64::from(table_penetration(hand.model(), &poses, 1.0).unwrap());
    let down = lowest + 0.02;
    let mut sunk = grasp.clone();
    sunk.translation.z -= down;
    let pose = Translation3::new(0.0, 0.0, -down) * object.pose();
    let sunk_object = SceneObject::from_prepared(&prepared, pose).unwrap();
    let verdict = validator.validate(&sunk_object, &prepared.pieces, &sunk).unwrap();
    assert!(verdict.touching.iter().all(|&t| t), "{verdict:?}");
    assert!(!verdict.passed && !verdict.held, "{verdict:?}");
    assert!((verdict.table_penetration - 0.02).abs() < 1e-4, "{verdict:?}");
    assert!(above.passed, "{above:?}");
}

/// The press closes only the fingers that touch, each by about `press_depth` into the object
/// (first order, through the Jacobian: the deepest surface point goes up to twice as deep as
/// the links turn); without one (`max_press` 0) the targets are the grasp.
#[test]
fn the_press_closes_the_touching_fingers_into_the_object() {
    let hand = SynthHand::shadow_hand().unwrap();
    let (object, _) = box_against_the_palm();
    let unpressed =
        Validator::new(&hand, ValidateParams { max_press: 0.0, ..ValidateParams::default() }).unwrap();
    let grasp = enveloping(&unpressed, &object);
    assert_eq!(unpressed.squeeze_targets(&object, &grasp).unwrap(), grasp.joints);

    let pressed = Validator::new(&hand, ValidateParams::default()).unwrap();
    let targets = pressed.squeeze_targets(&object, &grasp).unwrap();
    let model = hand.model();
    let moved = |name: &str| {
        let j = model.joint_index(name).unwrap();
        targets[j] - grasp.joints[j]
    };
    // MF, RF and LF were closed onto the box (`enveloping`); FF was left hooked in the air.
    let closed = ["MFJ2", "RFJ2", "LFJ2"].map(moved);
    assert!(closed.iter().all(|&d| d > 0.002), "{closed:?}");
    assert_eq!(moved("FFJ2"), 0.0, "FF touches nothing");
    let at_targets = HandState { joints: targets, ..grasp.clone() };
    let depth = f64::from(pressed.penetration(&object, &at_targets).unwrap());
    let planned = pressed.params().press_depth;
    assert!((0.5 * planned..2.0 * planned).contains(&depth), "pressed {depth} m deep, planned {planned} m");
}

#[test]
fn defaults_are_documented() {
    let p = ValidateParams::default();
    assert_eq!((p.press_depth, p.max_press, p.contact_distance), (0.005, 0.3, 0.005));
    assert_eq!((p.close_steps, p.hold_steps, p.touch_distance), (15, 100, 0.001));
    assert_eq!((p.max_displacement, p.max_penetration, p.max_table_penetration), (0.02, 0.001, 0.01));
    let reference = SimParams {
        table: false,
        finger_stiffness: 1000.0,
        object_friction: 3.0,
        hand_friction: 3.0,
        solver_iterations: 12,
        pgs_iterations: 4,
        ..SimParams::default()
    };
    assert_eq!(p.sim, reference);
    let err = ValidateParams { press_depth: f64::NAN, ..p.clone() }.validate().unwrap_err().to_string();
    assert!(err.contains("validate.press_depth"), "{err}");
    let err = ValidateParams { hold_steps: 0, ..p }.validate().unwrap_err().to_string();
    assert!(err.contains("validate.hold_steps"), "{err}");
}
