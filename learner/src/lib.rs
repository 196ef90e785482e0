//! # unidex-learner
//!
//! Consumes rollout chunks, runs PPO (teacher) or DAgger (student), publishes weights,
//! metrics and checkpoints.
//!
//! Not built yet: it lands with the actor–learner issue. The crate exists now so the workspace
//! has the layout every later change fills in.
