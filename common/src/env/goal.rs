//! A grasp goal (§B.2): where the hand root should be relative to the object, and the joint
//! angles of the grasp.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// A goal grasp: the hand root pose in the object frame and the 22 joint angles (radians).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Hand root (palm) pose in the object's frame.
    pub root_in_object: Isometry3<f32>,
    /// Joint angles in model joint order.
    pub joints: Vec<f32>,
}
