//! # unidex-proposer
//!
//! The proposer role of the design card: where grasp goals come from.
//!
//! - [`synth`]: grasp dataset synthesis (§A) — energy optimisation over the hand's pose and
//!   joints, validation in rapier, Q1, and one dataset file per object.
//! - [`so3`]: rotations — the equivolumetric grid, uniform draws, the group's volume.
//! - [`net`]: the models' building blocks on candle — parameters over one flat buffer,
//!   linear layers, PointNet++.
//! - [`ipdf`]: GraspIPDF, the density of the hand's rotation given the scene (§B.1).
//! - [`glow`]: GraspGlow, the flow over the translation and joints given the rotation.
//! - [`training`]: the training sets made from synthesis datasets, and the training loop
//!   with its checkpoints.
//! - [`propose`]: [`Proposer`](propose::Proposer), whole grasps for an object's surface from
//!   the two models.
//! - [`serve`]: the goal queryable on `unidex/<run>/goals`.
//! - [`Preset`]: the model sizes (paper, cpu, smoke), named once.
//! - [`ProposerError`]: what can go wrong, for every part of the crate.
//!
//! ContactNet, test-time adaptation and the baselines are not built yet.
#![deny(missing_docs)]

mod error;
pub mod glow;
pub mod ipdf;
pub mod net;
mod preset;
pub mod propose;
pub mod serve;
pub mod so3;
pub mod synth;
pub mod training;

pub use error::ProposerError;
pub use preset::Preset;

const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<ProposerError>();
};
