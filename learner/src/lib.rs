//! # unidex-learner
//!
//! The PPO teacher's learner core (UniDexGrasp §B.2, Table 3). Each module has one job:
//!
//! - [`presets`]: [`PpoConfig`], every hyper-parameter and network size once; the `paper`,
//!   `cpu` and `smoke` presets; a stable config hash.
//! - [`policy`]: the actor–critic ([`ActorCritic`]): PointNet on the object cloud, actor MLP with
//!   a learned log-std, critic MLP; acting, and weights as safetensors bytes.
//! - [`normalizer`]: running observation statistics, clipped normalisation.
//! - [`gae`]: generalised advantage estimation over a `[steps, envs]` chunk.
//! - [`ppo`]: the update ([`Ppo`]): clipped surrogate, value loss, KL-adaptive learning rate,
//!   gradient clipping, Adam; optimiser state as safetensors bytes.
//! - [`adam`]: Adam over the flat parameter buffer, with exportable moments.
//! - [`params`]: named tensors over one flat buffer; orthogonal initialisation.
//! - [`threads`]: the math thread pool, with denormals flushed to zero.
//! - [`trainer`]: the learner role over zenoh: rollout chunks in, weights and metrics out.
//! - [`checkpoint`]: weights, optimiser state and counters on disk, written atomically.
//!
//! The networks' forward and backward are written out by hand over `gemm` (`mlp`, `kernels`):
//! candle 0.11's autograd took 3–5× longer than PyTorch for the paper's update (BENCHMARKS.md),
//! and the tests check the hand-written gradients against candle's.
//!
//! ```
//! use unidex_learner::{Observations, Ppo, PpoBatch, PpoConfig, PolicyDims, math_pool};
//!
//! let mut cfg = PpoConfig::smoke();
//! cfg.net.cloud_points = 0; // no object cloud in this example
//! let mut ppo = Ppo::new(cfg, PolicyDims { state: 4, action: 2 }, 0);
//! let states = vec![0.5f32; 8 * 4];
//! let object = vec![0u32; 8];
//! let obs = Observations { states: &states, features: &[], object: &object };
//! let act = ppo.policy().act(&obs, &mut rand::rng()).unwrap();
//! let batch = PpoBatch {
//!     states, object, clouds: vec![],
//!     actions: act.actions, log_probs: act.log_probs, values: act.values.clone(),
//!     advantages: vec![1.0; 8], returns: act.values.iter().map(|v| v + 1.0).collect(),
//! };
//! let stats = math_pool(1).unwrap().install(|| ppo.update(&batch)).unwrap();
//! assert_eq!(stats.steps, 4); // 2 epochs × 2 minibatches
//! ```
#![deny(missing_docs)]

pub mod adam;
pub mod checkpoint;
mod error;
pub mod gae;
mod kernels;
mod mlp;
pub mod normalizer;
pub mod params;
pub mod policy;
pub mod ppo;
pub mod presets;
pub mod threads;
pub mod trainer;

pub use adam::Adam;
pub use error::LearnerError;
pub use gae::{Rollout, gae};
pub use normalizer::Normalizer;
pub use policy::{Act, ActorCritic, Observations, PolicyDims};
pub use ppo::{MinibatchStats, Ppo, PpoBatch, UpdateStats, ValidBatch, adapt_lr};
pub use presets::{NetConfig, PRESETS, PpoConfig};
pub use threads::{flush_denormals, math_pool};
