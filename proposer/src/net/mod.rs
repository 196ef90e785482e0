//! The proposal models' building blocks on candle: their parameters over one flat buffer
//! (what Adam steps and a checkpoint stores), linear layers and shared MLPs, and PointNet++.
//!
//! - [`params`]: [`Params`], every tensor of a model by name, as candle variables and as the
//!   flat buffer [`unidex_common::optim::Adam`] steps; safetensors bytes.
//! - [`mlp`]: [`Linear`] and [`Mlp`] (Linear, ReLU, …), torch's default initialisation.
//! - [`pointnet`]: PointNet, a shared MLP max-pooled.
//! - [`pointnet2`]: PointNet++ set abstraction (farthest points, ball query, shared MLP,
//!   max-pool) to one global feature.

pub mod mlp;
pub mod params;
pub mod pointnet;
pub mod pointnet2;

pub use mlp::{Linear, Mlp};
pub use params::Params;
pub use pointnet::PointNet;
pub use pointnet2::{Grouping, PointNet2, PointNet2Params, SetAbstractionParams};
