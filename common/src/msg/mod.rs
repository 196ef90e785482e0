//! The wire: every key expression and message schema of a run, in one place.
//!
//! | module | what |
//! |---|---|
//! | `keys.rs` | [`Keys`]: the key expressions of a run (`unidex/<run>/...`) |
//! | `envelope.rs` | the binary envelope: a safetensors file whose metadata names the schema and its version |
//! | `weights.rs` | [`WeightsMsg`]: a policy version's weights |
//! | `rollout.rs` | [`RolloutChunk`]: T steps × N environments from one actor |
//! | `metrics.rs` | [`Metrics`]: the learner's live figures, as JSON |
//! | `goals.rs` | [`GoalQuery`] and [`GoalReply`]: the proposer's queryable, an object cloud in, grasps out |
//!
//! Binary messages are safetensors files (readable with Python's `safetensors` and numpy);
//! their metadata carries `schema` (e.g. `unidex.rollout`) and `schema_version`. Metrics are
//! JSON objects with the same two fields. A message of another schema or version, or one that
//! does not decode, is refused with a [`MsgError`] that says which, never misread.

mod envelope;
mod error;
mod goals;
mod keys;
mod metrics;
mod rollout;
mod weights;

pub use envelope::{Array, Dtype, Envelope, Opened};
pub use error::MsgError;
pub use goals::{GoalQuery, GoalReply, MAX_QUERY_EXTENT, MAX_QUERY_GRASPS, MAX_QUERY_POINTS};
pub use keys::Keys;
pub use metrics::{Losses, Metrics};
pub use rollout::RolloutChunk;
pub use weights::WeightsMsg;

/// The schema version of every message this build writes and the only one it reads. Bump it
/// whenever a field changes meaning, shape or name.
pub const SCHEMA_VERSION: u32 = 3;
