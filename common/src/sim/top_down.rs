//! [`TopDownGrasp`]: the geometry of a grasp from above — palm down over an object, fingers
//! closed over its far edge, thumb under the palm — that proves the physics can hold what it
//! picks up. It is the environment's default goal; the scripted policy that executes a goal
//! (approach, close, lift) is `unidex_actor::env::ScriptedGrasp`.
//!
//! It knows only the object's resting centre and height: the fingers hook over the far edge
//! of the object's top and the thumb closes under the palm, so lifting carries the object by
//! friction. Measured on the bundled boxes in `BENCHMARKS.md`.

use crate::hand::Actuation;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::error::SimError;

/// The grasp's numbers (ShadowHand actuator names). Lengths in metres, angles in radians.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TopDownGrasp {
    /// Height of the hand root above the object's top: the palm's half thickness (0.011)
    /// plus a gap. Default 0.016.
    pub root_height: f32,
    /// Distance along the fingers from the root to the object's centre. Default 0.10: the
    /// object's far edge lies under the middle phalanges.
    pub reach: f32,
    /// Closed targets of J2 and J1 of the four fingers (J0 follows J1). Default [1.2, 1.3].
    pub finger_flex: [f32; 2],
    /// Closed targets of THJ4, THJ3, THJ2, THJ1, THJ0. Default [0.5, 0.5, 0, 0, −0.5].
    pub thumb: [f32; 5],
}

impl Default for TopDownGrasp {
    fn default() -> Self {
        Self { root_height: 0.016, reach: 0.10, finger_flex: [1.2, 1.3], thumb: [0.5, 0.5, 0.0, 0.0, -0.5] }
    }
}

/// The fingers the flex applies to, by actuator-name prefix.
const FINGERS: [&str; 4] = ["FF", "MF", "RF", "LF"];
/// The thumb actuators, in the order of [`TopDownGrasp::thumb`].
const THUMB: [&str; 5] = ["THJ4", "THJ3", "THJ2", "THJ1", "THJ0"];

impl TopDownGrasp {
    /// The hand root pose over an object resting with its centre at `center` and its top at
    /// `top` (world z): palm facing down, fingers along world +x, thumb toward world +y.
    #[must_use]
    pub fn root_pose(&self, center: &Point3<f32>, top: f32) -> Isometry3<f32> {
        // Palm frame x → world y, y → world z (the palm faces −y, so down), z → world x.
        let axes = Matrix3::from_columns(&[Vector3::y(), Vector3::z(), Vector3::x()]);
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
        Isometry3::from_parts(
            Translation3::new(center.x - self.reach, center.y, top + self.root_height),
            rotation,
        )
    }

    /// The closed finger targets, in `actuation`'s finger order; actuators the grasp does
    /// not name stay at 0. Fails if the hand lacks one of the ShadowHand actuators it names.
    pub fn closed_fingers(&self, actuation: &Actuation) -> Result<Vec<f32>, SimError> {
        let names: Vec<&str> = actuation.actuators[actuation.len() - actuation.finger_count()..]
            .iter()
            .map(|a| a.name.as_str())
            .collect();
        let mut out = vec![0.0; names.len()];
        let mut set = |name: String, value: f32| -> Result<(), SimError> {
            let i = names.iter().position(|n| *n == name).ok_or_else(|| SimError::InvalidHand {
                reason: format!("the top-down grasp needs actuator {name}"),
            })?;
            out[i] = value;
            Ok(())
        };
        for finger in FINGERS {
            set(format!("{finger}J2"), self.finger_flex[0])?;
            set(format!("{finger}J1"), self.finger_flex[1])?;
        }
        for (name, &value) in THUMB.iter().zip(&self.thumb) {
            set((*name).to_owned(), value)?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use crate::hand::HandModel;

    use super::*;

    #[test]
    fn defaults_are_the_documented_ones() {
        let s = TopDownGrasp::default();
        assert_eq!((s.root_height, s.reach, s.finger_flex), (0.016, 0.10, [1.2, 1.3]));
        assert_eq!(s.thumb, [0.5, 0.5, 0.0, 0.0, -0.5]);
    }

    #[test]
    fn the_palm_faces_down_and_the_fingers_point_along_x() {
        let s = TopDownGrasp::default();
        let root = s.root_pose(&Point3::new(0.0, 0.0, 0.02), 0.04);
        assert!((root.rotation * -Vector3::y() - -Vector3::z()).norm() < 1e-6);
        assert!((root.rotation * Vector3::z() - Vector3::x()).norm() < 1e-6);
        assert!((root.translation.vector - Vector3::new(-0.10, 0.0, 0.056)).norm() < 1e-6);
        let fingers = s.closed_fingers(&Actuation::new(&HandModel::shadow_hand())).unwrap();
        assert_eq!(fingers.len(), 18);
        assert_eq!(fingers.iter().filter(|&&v| v == 1.2).count(), 4);
    }
}
