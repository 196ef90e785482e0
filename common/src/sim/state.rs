//! [`SimState`]: what a tabletop world is doing, as plain data.

use nalgebra::{Isometry3, Vector3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::record::{Pose, as_pose};

/// The state of a tabletop world after a step, in the world frame (z up, table top at z = 0).
///
/// Filled by [`Tabletop::state`](super::Tabletop::state) without allocating once its vectors
/// have the hand's length, so one value can be reused every step. Recordings store it as it
/// serialises: poses as [`Pose`], vectors as `[x, y, z]`, every f32 in its shortest
/// round-trip form, so a state read back is bit for bit the state written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SimState {
    /// Pose of the hand's root link (the palm frame of the model).
    #[serde(with = "as_pose")]
    #[schemars(with = "Pose")]
    pub root: Isometry3<f32>,
    /// Linear velocity of the palm's centre of mass (m/s).
    #[schemars(with = "[f32; 3]")]
    pub root_linvel: Vector3<f32>,
    /// Angular velocity of the palm (rad/s).
    #[schemars(with = "[f32; 3]")]
    pub root_angvel: Vector3<f32>,
    /// Joint values (rad or m), one per model joint (22 for the ShadowHand), read from the
    /// links' relative poses.
    pub joints: Vec<f32>,
    /// Joint velocities (rad/s or m/s), same order.
    pub joint_vel: Vec<f32>,
    /// Pose of the object's frame (the frame its mesh and pieces are given in).
    #[serde(with = "as_pose")]
    #[schemars(with = "Pose")]
    pub object: Isometry3<f32>,
    /// Linear velocity of the object's centre of mass (m/s).
    #[schemars(with = "[f32; 3]")]
    pub object_linvel: Vector3<f32>,
    /// Angular velocity of the object (rad/s).
    #[schemars(with = "[f32; 3]")]
    pub object_angvel: Vector3<f32>,
}

impl SimState {
    /// Whether every number in the state is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        let iso = |i: &Isometry3<f32>| {
            i.translation.vector.iter().chain(i.rotation.coords.iter()).all(|v| v.is_finite())
        };
        let vec = |v: &Vector3<f32>| v.iter().all(|x| x.is_finite());
        iso(&self.root)
            && iso(&self.object)
            && vec(&self.root_linvel)
            && vec(&self.root_angvel)
            && vec(&self.object_linvel)
            && vec(&self.object_angvel)
            && self.joints.iter().chain(&self.joint_vel).all(|v| v.is_finite())
    }

    /// The bit patterns of every number, in a fixed order: equal iff two states are
    /// bit-identical (what determinism checks compare; `==` would call −0 and 0 equal).
    pub fn bits(&self) -> Vec<u32> {
        let iso = |i: &Isometry3<f32>| {
            i.translation.vector.iter().chain(i.rotation.coords.iter()).copied().collect::<Vec<_>>()
        };
        iso(&self.root)
            .into_iter()
            .chain(self.root_linvel.iter().copied())
            .chain(self.root_angvel.iter().copied())
            .chain(self.joints.iter().copied())
            .chain(self.joint_vel.iter().copied())
            .chain(iso(&self.object))
            .chain(self.object_linvel.iter().copied())
            .chain(self.object_angvel.iter().copied())
            .map(f32::to_bits)
            .collect()
    }
}
