//! The variables of one grasp and vectors in their tangent space.
//!
//! The root rotation is a unit quaternion; gradients and steps for it are world-frame rotation
//! vectors about the root origin (`R ← exp([ω]×)·R`), so the optimiser never leaves SO(3) and
//! no Euler-angle singularity can stall it.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// One hand's pose: the floating root plus one value per movable joint.
///
/// The state itself keeps no coupling; synthesis keeps its grasps coupled (the ShadowHand's
/// J0 = 1.14·J1) through [`crate::synth::coupling::Coupling`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandState {
    /// Position of the root (palm) frame's origin in the world (m).
    pub translation: Vector3<f64>,
    /// Orientation of the root frame in the world.
    pub rotation: UnitQuaternion<f64>,
    /// One value per joint of [`unidex_common::hand::HandModel::joints`], in that order (rad
    /// or m).
    pub joints: Vec<f64>,
}

impl HandState {
    /// The root frame's pose in the world.
    #[must_use]
    pub fn root(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation), self.rotation)
    }

    /// Moves the state by `delta`: translation and joints added, the rotation turned by
    /// `exp([delta.rotation]×)` on the left (about world axes through the root origin).
    pub fn retract(&mut self, delta: &Tangent) {
        self.translation += delta.translation;
        self.rotation = UnitQuaternion::from_scaled_axis(delta.rotation) * self.rotation;
        for (q, d) in self.joints.iter_mut().zip(&delta.joints) {
            *q += d;
        }
    }
}

/// A vector in a [`HandState`]'s tangent space: a gradient or a step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Tangent {
    /// Along the root translation (per m for a gradient, m for a step).
    pub translation: Vector3<f64>,
    /// Along world rotation vectors about the root origin (per rad, or rad).
    pub rotation: Vector3<f64>,
    /// Along each joint (per rad or m, or rad or m).
    pub joints: Vec<f64>,
}

impl Tangent {
    /// The zero vector for a hand with `dof` joints.
    #[must_use]
    pub fn zeros(dof: usize) -> Self {
        Self { translation: Vector3::zeros(), rotation: Vector3::zeros(), joints: vec![0.0; dof] }
    }

    /// Number of components: 6 root components plus the joints.
    #[must_use]
    pub fn len(&self) -> usize {
        6 + self.joints.len()
    }

    /// Always false: there are six root components (clippy wants the pair with `len`).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The components in a fixed order: translation x, y, z, rotation x, y, z, joints.
    pub fn iter(&self) -> impl Iterator<Item = f64> + '_ {
        self.translation.iter().chain(self.rotation.iter()).chain(&self.joints).copied()
    }

    /// The components, mutable, in the order of [`Tangent::iter`].
    pub fn iter_mut(&mut self) -> impl Iterator<Item = &mut f64> {
        self.translation.iter_mut().chain(self.rotation.iter_mut()).chain(self.joints.iter_mut())
    }

    /// Sets every component to zero, keeping the joint count.
    pub fn set_zero(&mut self) {
        self.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Whether every component is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.iter().all(f64::is_finite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retract_composes_rotations_on_the_left() {
        let mut s = HandState {
            translation: Vector3::new(0.1, 0.0, 0.0),
            rotation: UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0),
            joints: vec![0.5],
        };
        let start = s.clone();
        let mut d = Tangent::zeros(1);
        d.rotation.z = 0.2;
        d.joints[0] = -0.1;
        s.retract(&d);
        let expected = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2) * start.rotation;
        assert!(s.rotation.angle_to(&expected) < 1e-12);
        assert_eq!(s.translation, start.translation);
        assert!((s.joints[0] - 0.4).abs() < 1e-15);
        assert_eq!(d.len(), 7);
        assert_eq!(d.iter().collect::<Vec<_>>(), vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.2, -0.1]);
    }
}
