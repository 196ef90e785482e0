//! The policy the actors run and the learner trains (UniDexGrasp §B.2, Table 3): one definition
//! of the networks, their weights' format and their hyper-parameter presets for both roles.
//!
//! - [`ppo_config`]: [`PpoConfig`], every hyper-parameter and network size once; the `paper`,
//!   `cpu` and `smoke` presets; a stable config hash.
//! - [`actor_critic`]: the actor–critic ([`ActorCritic`]): PointNet on the object cloud, actor
//!   MLP with a learned log-std, critic MLP; acting, and weights as safetensors bytes.
//! - [`mlp`]: one ELU MLP over a slice of the flat parameter buffer, forward and backward.
//! - [`normalizer`]: running observation statistics, clipped normalisation.
//! - [`layout`]: the weights' layout, named tensors over one flat buffer; orthogonal
//!   initialisation; safetensors bytes.
//! - [`threads`]: the math thread pool, with denormals flushed to zero.
//!
//! The networks' forward and backward are written out by hand over `gemm` (`mlp` and its
//! kernels): candle 0.11's autograd took 3–5× longer than PyTorch for the paper's update
//! (BENCHMARKS.md), and the learner's tests check the hand-written gradients against candle's.

pub mod actor_critic;
mod error;
mod kernels;
pub mod layout;
pub mod mlp;
pub mod normalizer;
pub mod ppo_config;
pub mod threads;

pub use actor_critic::{Act, ActorCritic, HALF_LN_TAU, Observations, PolicyDims, WEIGHTS_FORMAT};
pub use error::PolicyError;
pub use normalizer::Normalizer;
pub use ppo_config::{NetConfig, PRESETS, PpoConfig};
pub use threads::{flush_denormals, math_pool};
