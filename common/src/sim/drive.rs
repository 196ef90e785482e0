//! Commands in, targets out: the 6 root commands become a root pose target, the 18 finger
//! targets become 22 joint targets through the tendon coupling. Whatever arrives, only finite,
//! in-range numbers leave; what had to be replaced or clamped is counted.

use crate::hand::{Actuation, HandModel};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::error::SimError;
use super::hand::Hand;
use super::params::SimParams;

/// How many command values could not be used as given, since the world was built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RejectedInputs {
    /// NaN or infinite values, replaced (root: by 0, fingers: by the target in force).
    pub non_finite: u64,
    /// Finite values outside their range (root: [−1, 1], fingers and placed joints: the
    /// joint's limits), clamped.
    pub out_of_range: u64,
}

impl RejectedInputs {
    /// All values that were replaced or clamped.
    #[must_use]
    pub fn total(&self) -> u64 {
        self.non_finite + self.out_of_range
    }

    /// `value` clamped into `[lo, hi]`, or `fallback` when it is not finite; counted.
    pub(crate) fn admit(&mut self, value: f32, lo: f32, hi: f32, fallback: f32) -> f32 {
        if !value.is_finite() {
            self.non_finite += 1;
            fallback
        } else if value < lo || value > hi {
            self.out_of_range += 1;
            value.clamp(lo, hi)
        } else {
            value
        }
    }
}

/// The actuation state of one world: the targets in force and the rejection counts.
#[derive(Clone, Debug)]
pub(crate) struct Drive {
    actuation: Actuation,
    /// The 18 finger targets in force (rad), `Actuation` order.
    fingers: Vec<f32>,
    /// Scratch for their expansion to one target per joint (rad); `Hand::targets` holds the
    /// targets in force.
    joints: Vec<f32>,
    /// The root pose target in force.
    root: Isometry3<f32>,
    rejected: RejectedInputs,
}

impl Drive {
    pub(crate) fn new(model: &HandModel, joints: &[f32]) -> Self {
        let actuation = Actuation::new(model);
        let fingers = actuation.finger_joints().iter().map(|&j| joints[j]).collect();
        Self {
            actuation,
            fingers,
            joints: vec![0.0; joints.len()],
            root: Isometry3::identity(),
            rejected: RejectedInputs::default(),
        }
    }

    /// Number of finger actuators.
    pub(crate) fn finger_count(&self) -> usize {
        self.fingers.len()
    }

    /// Makes `root` and `joints` (one per joint, in range) the targets in force.
    pub(crate) fn reset(&mut self, root: &Isometry3<f32>, joints: &[f32]) {
        self.root = *root;
        for (f, &j) in self.fingers.iter_mut().zip(self.actuation.finger_joints()) {
            *f = joints[j];
        }
    }

    /// The root target in force.
    pub(crate) fn root(&self) -> &Isometry3<f32> {
        &self.root
    }

    /// Counts so far.
    pub(crate) fn rejected(&self) -> RejectedInputs {
        self.rejected
    }

    /// Counts a placed value that is out of range; returns it clamped.
    pub(crate) fn admit_placed(&mut self, value: f32, lo: f32, hi: f32) -> f32 {
        self.rejected.admit(value, lo, hi, value)
    }

    /// Moves the root target by one control step of `command` (see
    /// [`SimParams`](super::SimParams): translation along and rotation about world axes).
    pub(crate) fn command_root(&mut self, command: &[f32; 6], params: &SimParams) -> Isometry3<f32> {
        let mut c = [0.0; 6];
        for (out, &value) in c.iter_mut().zip(command) {
            *out = self.rejected.admit(value, -1.0, 1.0, 0.0);
        }
        let shift = Vector3::new(c[0], c[1], c[2]) * params.root_translation_step;
        let turn =
            UnitQuaternion::from_scaled_axis(Vector3::new(c[3], c[4], c[5]) * params.root_rotation_step);
        let mut rotation = turn * self.root.rotation;
        // Renormalised so rounding never accumulates over the thousands of steps a target lives.
        rotation.renormalize_fast();
        self.root = Isometry3::from_parts(Translation3::from(self.root.translation.vector + shift), rotation);
        self.root
    }

    /// Takes the 18 finger targets (rad): each non-finite one keeps the target in force, each
    /// out of range is clamped; returns the 22 joint targets (coupled joints follow through
    /// [`Actuation::expand`]).
    pub(crate) fn command_fingers(&mut self, fingers: &[f32], hand: &Hand) -> Result<&[f32], SimError> {
        if fingers.len() != self.fingers.len() {
            return Err(SimError::Shape {
                what: "finger targets",
                expected: self.fingers.len(),
                got: fingers.len(),
            });
        }
        for ((target, &value), &j) in self.fingers.iter_mut().zip(fingers).zip(self.actuation.finger_joints())
        {
            let (lo, hi) = hand.range(j);
            *target = self.rejected.admit(value, lo, hi, *target);
        }
        self.actuation
            .expand(&self.fingers, &mut self.joints)
            .expect("finger and joint buffers are sized from the same model");
        Ok(&self.joints)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn admit_replaces_and_counts() {
        let mut r = RejectedInputs::default();
        assert_eq!(r.admit(0.5, -1.0, 1.0, 0.0), 0.5);
        assert_eq!(r.admit(f32::NAN, -1.0, 1.0, 0.25), 0.25);
        assert_eq!(r.admit(f32::NEG_INFINITY, -1.0, 1.0, 0.0), 0.0);
        assert_eq!(r.admit(3.0, -1.0, 1.0, 0.0), 1.0);
        assert_eq!(r, RejectedInputs { non_finite: 2, out_of_range: 1 });
        assert_eq!(r.total(), 3);
    }
}
