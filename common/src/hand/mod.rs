//! The robot hand.
//!
//! - [`model`]: the hand as plain data ([`HandModel`]: links, joints, collision primitives).
//! - [`urdf`]: loading any URDF into a [`HandModel`], with errors that name the element.
//! - [`points`]: fingertips, contact candidates and penetration keypoints ([`HandPoints`]).
//! - [`actuation`]: the 24 actuators and the 18 → 22 coupling expansion ([`Actuation`]).
//! - [`kinematics`]: fast batched forward kinematics on the CPU ([`Kinematics`]).
//! - [`sdf`]: the analytic hand signed distance on the CPU ([`HandSdf`]).
//! - [`tensor_hand`]: differentiable kinematics and SDF in candle ([`TensorHand`]).

pub mod actuation;
mod error;
pub mod kinematics;
mod mesh_hull;
pub mod model;
pub mod points;
pub mod sdf;
pub mod tensor_hand;
pub mod urdf;

pub use actuation::{Actuation, Actuator, ActuatorTarget};
pub use error::HandError;
pub use kinematics::{JointMotion, Kinematics, points_in_world};
pub use model::{HandModel, Joint, JointKind, Link, Mimic, Primitive, ROOT_DOF_NAMES};
pub use points::{HandPoints, LinkPoint};
pub use sdf::HandSdf;
pub use tensor_hand::{LinkFrames, TensorHand};
pub use urdf::{load_urdf, parse_urdf};
