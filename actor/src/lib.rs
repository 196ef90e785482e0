//! # unidex-actor
//!
//! The stateless worker of the design card: holds N rapier tabletop environments, pulls the
//! newest policy weights, asks the proposer for goals, steps and publishes rollout chunks.
//!
//! - [`env`](mod@env): the grasping task on [`unidex_common::sim`]: episodes, observations, rewards, N in parallel.
//! - [`act`]: a policy acting on the environments (observations split, features cached).
//! - [`worker`]: the actor role over zenoh: weights in, rollout chunks out.
//! - [`record`]: episodes into MCAP recordings, and recordings re-simulated bit for bit.
#![deny(missing_docs)]

pub mod act;
pub mod env;
pub mod record;
pub mod worker;
