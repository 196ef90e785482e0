//! # unidex-proposer
//!
//! The proposer role of the design card: where grasp goals come from.
//!
//! - [`synth`]: grasp dataset synthesis (§A) — energy optimisation over the hand's pose and
//!   joints, validation in rapier, Q1, and one dataset file per object.
//! - [`ProposerError`]: what can go wrong, for every part of the crate.
//!
//! The proposal models (GraspIPDF, GraspGlow, ContactNet, test-time adaptation) and the zenoh
//! queryable that serves their goals are not built yet; they will sit beside [`synth`].
#![deny(missing_docs)]

mod error;
pub mod synth;

pub use error::ProposerError;

const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<ProposerError>();
};
