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

/// The enveloping grasp holds in all six directions within 2 cm, does not go 1 mm into the
/// box, and has contacts whose normals nearly cancel (low E_fc).
#[test]
fn an_enveloping_grasp_of_a_box_passes() {
    let hand = SynthHand::shadow_hand().unwrap();
    let validator = Validator::new(&hand, ValidateParams::default()).unwrap();
    let (object, prepared) = box_against_the_palm();
    let grasp = enveloping(&validator, &object);
    let verdict = validator.validate(&object, &prepared.pieces, &grasp).unwrap();
    assert!(verdict.passed, "{verdict:?}");
    assert!(verdict.penetration <= 0.001 && verdict.table_penetration == 0.0);
    let (fc, dis) = best_force_closure(&hand, &object, &grasp);
    // Four parallel normals would give 16; an initial grasp's typically several.
    assert!(fc < 0.5 && dis < 0.008, "E_fc {fc}, E_dis {dis}");
}

/// The same grasp pushed 5 mm into the box fails on penetration; the hand opened flat next to
/// the box touches nothing and lets it fall in every direction but the one into the palm.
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
    assert!(!verdict.passed, "{verdict:?}");
    let fell = verdict.held.iter().filter(|&&h| !h).count();
    assert!(fell >= 5, "{verdict:?}");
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
    assert!(verdict.held.iter().all(|&h| h) && !verdict.passed, "{verdict:?}");
    assert!((verdict.table_penetration - 0.02).abs() < 1e-4, "{verdict:?}");
    assert!(above.passed, "{above:?}");
}

/// The press is what holds: the enveloping grasp's fingers closed to the grasp itself (no
/// press) let the box go, and the press's targets close only the joints of fingers that touch.
#[test]
fn the_press_holds_the_grasp() {
    let hand = SynthHand::shadow_hand().unwrap();
    let (object, prepared) = box_against_the_palm();
    let unpressed =
        Validator::new(&hand, ValidateParams { press_force: 0.0, ..ValidateParams::default() }).unwrap();
    let grasp = enveloping(&unpressed, &object);
    assert_eq!(unpressed.squeeze_targets(&object, &grasp).unwrap(), grasp.joints);
    let verdict = unpressed.validate(&object, &prepared.pieces, &grasp).unwrap();
    assert!(!verdict.passed, "{verdict:?}");

    let pressed = Validator::new(&hand, ValidateParams::default()).unwrap();
    let targets = pressed.squeeze_targets(&object, &grasp).unwrap();
    let model = hand.model();
    let moved = |name: &str| {
        let j = model.joint_index(name).unwrap();
        targets[j] - grasp.joints[j]
    };
    // MF, RF and LF were closed onto the box (`enveloping`); FF was left hooked in the air.
    assert!(moved("MFJ2") > 0.01 && moved("RFJ2") > 0.01 && moved("LFJ2") > 0.01, "{targets:?}");
    assert_eq!(moved("FFJ2"), 0.0, "FF touches nothing");
}

#[test]
fn defaults_are_documented() {
    let p = ValidateParams::default();
    assert_eq!((p.press_force, p.max_press, p.contact_distance), (4.0, 0.3, 0.005));
    assert_eq!((p.close_duration, p.duration), (0.25, 1.0));
    assert_eq!((p.max_displacement, p.max_penetration, p.max_table_penetration), (0.02, 0.001, 0.01));
    assert_eq!(p.sim, SimParams { table: false, ..SimParams::default() });
    assert_eq!((p.close_steps(), p.steps()), (15, 60));
    let err = ValidateParams { press_force: f64::NAN, ..p }.validate().unwrap_err().to_string();
    assert!(err.contains("validate.press_force"), "{err}");
}
