//! # unidex-learner
//!
//! The PPO teacher's learner core (UniDexGrasp §B.2, Table 3); the networks it trains and their
//! presets are [`unidex_common::policy`], shared with the actors. Each module has one job:
//!
//! - [`gae`](mod@gae): generalised advantage estimation over a `[steps, envs]` chunk.
//! - [`ppo`]: the update ([`Ppo`]): clipped surrogate, value loss, KL-adaptive learning rate,
//!   gradient clipping, Adam ([`unidex_common::optim`]); optimiser state as safetensors bytes.
//! - [`trainer`]: the learner role over zenoh: rollout chunks in, weights and metrics out.
//! - [`checkpoint`]: weights, optimiser state and counters on disk, written atomically.
//!
//! ```
//! use unidex_common::policy::{Observations, PolicyDims, PpoConfig, math_pool};
//! use unidex_learner::{Ppo, PpoBatch};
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

pub mod checkpoint;
mod error;
pub mod gae;
pub mod ppo;
pub mod trainer;

pub use error::LearnerError;
pub use gae::{Rollout, gae};
pub use ppo::{MinibatchStats, Ppo, PpoBatch, UpdateStats, ValidBatch, adapt_lr};
