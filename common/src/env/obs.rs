//! The observation vector's layout: one table of fields, in order, with their sizes.
//!
//! Robot state follows Table 1 of the reference, with one deliberate difference: Table 1 lists
//! 18 joint positions and velocities (the actuated ones); the coupled J0 joints are real joints
//! in our simulation and can lag their tendon, so all 22 are observed. Rotations: root and goal
//! root as 3×3 matrices (row-major, continuous for networks), fingertips and the object as unit
//! quaternions (w, x, y, z) as in Table 1. All world quantities are in the canonical frame (see
//! the actor's state canonicalisation), positions in metres.
//!
//! The object's point cloud (object frame, [`ObsConfig::cloud_points`] points) is part of what
//! the teacher observes but not of this vector: it is constant for an object, so it is read
//! from the object once (and its PointNet feature computed once per weights version), not
//! copied into every step's row.

use std::ops::Range;

use serde::{Deserialize, Serialize};

/// Which optional parts the observation has.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ObsConfig {
    /// Include the goal (hand root pose in the object frame + joint angles). Default true;
    /// false for the non-goal-conditioned variant.
    pub goal: bool,
    /// Observe the object point cloud (object frame), beside the vector. Default true (the
    /// teacher's input).
    pub point_cloud: bool,
    /// Points in the cloud. Default 2048 (§C.1).
    pub cloud_points: usize,
}

impl Default for ObsConfig {
    fn default() -> Self {
        Self { goal: true, point_cloud: true, cloud_points: 2048 }
    }
}

/// A named part of the observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsField {
    /// Joint positions (rad), one per joint.
    JointPos,
    /// Joint velocities (rad/s).
    JointVel,
    /// Actuator forces/torques last applied (N, N·m), one per actuator.
    DofForce,
    /// Fingertip positions (m), 3 per fingertip.
    FingertipPos,
    /// Fingertip orientations, a quaternion (w, x, y, z) per fingertip.
    FingertipRot,
    /// Fingertip linear velocities (m/s).
    FingertipLinVel,
    /// Fingertip angular velocities (rad/s).
    FingertipAngVel,
    /// Contact force on each distal link (N).
    FingertipForce,
    /// Contact torque on each distal link about its origin (N·m).
    FingertipTorque,
    /// Hand root position (m).
    RootPos,
    /// Hand root rotation matrix, row-major.
    RootRot,
    /// The previous action, one value per actuator in [−1, 1].
    PrevAction,
    /// Object position (m).
    ObjectPos,
    /// Object orientation quaternion (w, x, y, z).
    ObjectRot,
    /// Object linear velocity (m/s).
    ObjectLinVel,
    /// Object angular velocity (rad/s).
    ObjectAngVel,
    /// Goal hand root position in the object frame (m).
    GoalRootPos,
    /// Goal hand root rotation in the object frame, row-major matrix.
    GoalRootRot,
    /// Goal joint angles (rad).
    GoalJoints,
}

/// How a field's size is found.
#[derive(Clone, Copy)]
enum Size {
    Fixed(usize),
    PerJoint,
    PerActuator,
    PerFingertip(usize),
}

/// The order of the observation; the one place it is written down.
const FIELDS: &[(ObsField, Size)] = &[
    (ObsField::JointPos, Size::PerJoint),
    (ObsField::JointVel, Size::PerJoint),
    (ObsField::DofForce, Size::PerActuator),
    (ObsField::FingertipPos, Size::PerFingertip(3)),
    (ObsField::FingertipRot, Size::PerFingertip(4)),
    (ObsField::FingertipLinVel, Size::PerFingertip(3)),
    (ObsField::FingertipAngVel, Size::PerFingertip(3)),
    (ObsField::FingertipForce, Size::PerFingertip(3)),
    (ObsField::FingertipTorque, Size::PerFingertip(3)),
    (ObsField::RootPos, Size::Fixed(3)),
    (ObsField::RootRot, Size::Fixed(9)),
    (ObsField::PrevAction, Size::PerActuator),
    (ObsField::ObjectPos, Size::Fixed(3)),
    (ObsField::ObjectRot, Size::Fixed(4)),
    (ObsField::ObjectLinVel, Size::Fixed(3)),
    (ObsField::ObjectAngVel, Size::Fixed(3)),
    (ObsField::GoalRootPos, Size::Fixed(3)),
    (ObsField::GoalRootRot, Size::Fixed(9)),
    (ObsField::GoalJoints, Size::PerJoint),
];

/// Offsets of every field in the flat observation vector for one hand and config.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObsLayout {
    fields: Vec<(ObsField, Range<usize>)>,
    len: usize,
    cloud_points: usize,
}

impl ObsLayout {
    /// The layout for a hand with `joints` joints, `actuators` actuators and `fingertips`
    /// fingertips (22, 24, 5 for the ShadowHand).
    pub fn new(joints: usize, actuators: usize, fingertips: usize, config: &ObsConfig) -> Self {
        let mut fields = Vec::with_capacity(FIELDS.len());
        let mut at = 0;
        for &(field, size) in FIELDS {
            let enabled = match field {
                ObsField::GoalRootPos | ObsField::GoalRootRot | ObsField::GoalJoints => config.goal,
                _ => true,
            };
            let n = if !enabled {
                0
            } else {
                match size {
                    Size::Fixed(n) => n,
                    Size::PerJoint => joints,
                    Size::PerActuator => actuators,
                    Size::PerFingertip(k) => k * fingertips,
                }
            };
            fields.push((field, at..at + n));
            at += n;
        }
        let cloud_points = if config.point_cloud { config.cloud_points } else { 0 };
        Self { fields, len: at, cloud_points }
    }

    /// The range of `field` (empty when the config leaves it out).
    pub fn range(&self, field: ObsField) -> Range<usize> {
        self.fields.iter().find(|(f, _)| *f == field).map(|(_, r)| r.clone()).unwrap_or(0..0)
    }

    /// Every field in order with its range.
    pub fn fields(&self) -> impl Iterator<Item = (ObsField, Range<usize>)> + '_ {
        self.fields.iter().cloned()
    }

    /// Total length of one observation.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the observation is empty (never, for a real hand).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Points of the object cloud observed beside the vector (0: none), the first this many
    /// of the object's sampled cloud.
    pub fn cloud_points(&self) -> usize {
        self.cloud_points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shadow_hand_layout_is_contiguous_and_sized_as_documented() {
        let layout = ObsLayout::new(22, 24, 5, &ObsConfig::default());
        let mut at = 0;
        for (_, r) in layout.fields() {
            assert_eq!(r.start, at, "fields are contiguous");
            at = r.end;
        }
        assert_eq!(at, layout.len());
        // Table 1 (22 joints observed) + object oracle 13 + goal 3 + 9 + 22; the cloud beside.
        let robot = 22 + 22 + 24 + 5 * (3 + 4 + 3 + 3 + 3 + 3) + 3 + 9 + 24;
        assert_eq!(layout.len(), robot + 13 + 34);
        assert_eq!(layout.cloud_points(), 2048);
        assert_eq!(layout.range(ObsField::JointPos), 0..22);
    }

    #[test]
    fn non_goal_conditioned_layout_drops_goal_and_cloud() {
        let layout =
            ObsLayout::new(22, 24, 5, &ObsConfig { goal: false, point_cloud: false, cloud_points: 2048 });
        assert!(layout.range(ObsField::GoalJoints).is_empty());
        assert_eq!(layout.cloud_points(), 0);
    }

    #[test]
    fn documented_defaults_hold() {
        let c = ObsConfig::default();
        assert!(c.goal && c.point_cloud);
        assert_eq!(c.cloud_points, 2048);
    }
}
