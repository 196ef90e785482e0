//! # unidex-common
//!
//! Everything two unidex roles share. Each module has one job:
//!
//! - [`hand`]: the robot hand — URDF loading into a kinematic tree, batched forward kinematics
//!   (a fast CPU one and a differentiable candle one), the actuator couplings, the hand's
//!   contact/keypoint data and the analytic hand SDF.
//! - [`objects`]: the object library — procedural categories, mesh import, canonicalisation,
//!   convex decomposition, surface point clouds, splits and manifests.
//! - [`atomic_file`]: files written whole or not at all (temporary file, sync, rename).
//! - [`config`]: how a parameters file is laid over a preset, one rule for every preset.
//! - [`glam_bridge`]: the one place where nalgebra values meet parry/rapier's glam types.
//! - [`env`](mod@env): what the grasping environment means: observation layout, reward, goals.
//! - [`metrics`]: the grasp metrics of §C.3.1 — Q1 (the ε-metric), object and table
//!   penetration, and the diversity of grasp sets.
//! - [`policy`]: the actor–critic networks, their safetensors weights and the PPO
//!   hyper-parameter presets — what the actors run and the learner trains.
//! - [`optim`]: Adam over a flat parameter buffer, its moments as safetensors.
//! - [`msg`]: the wire — the key expressions of a run and every message schema.
//! - [`record`]: recordings — the MCAP channels of rollouts and runs, written and read back.
//! - [`sim`]: the physics of one tabletop world (table, object, hand) on rapier, which the
//!   actors' environments and the proposer's grasp validation both step.
#![deny(missing_docs)]

pub mod atomic_file;
pub mod config;
pub mod env;
pub mod glam_bridge;
pub mod hand;
pub mod metrics;
pub mod msg;
pub mod objects;
pub mod optim;
pub mod policy;
pub mod record;
pub mod sim;
