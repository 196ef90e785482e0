//! # unidex-actor
//!
//! The stateless worker of the design card: holds N rapier tabletop environments, pulls the
//! newest policy weights, asks the proposer for goals, steps and publishes rollout chunks.
//!
//! Not built yet: the environment lands with the tabletop-environment issue and the zenoh
//! worker with the actor–learner issue. The crate exists now so the workspace has the layout
//! every later change fills in.
