//! [`Metrics`]: the learner's live figures, one JSON object per update.

use serde::{Deserialize, Serialize};

use super::{MsgError, SCHEMA_VERSION};

const SCHEMA: &str = "unidex.metrics";

/// The oldest metrics version still read: version 3 only added fields, which default.
const READABLE_SINCE: u32 = 2;

/// What the learner publishes after every update on `unidex/<run>/metrics`. Plain JSON so any
/// zenoh client can read it; `schema` and `schema_version` as in every message.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Metrics {
    /// Always `unidex.metrics`.
    pub schema: String,
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// The run id.
    pub run: String,
    /// Seconds since the learner started (this process).
    pub wall_s: f64,
    /// The weights version published after this update.
    pub version: u64,
    /// Updates done (over the whole run, resumes included).
    pub updates: u64,
    /// Environment steps consumed (over the whole run).
    pub env_steps: u64,
    /// Environment steps per second over the last update interval.
    pub fps: f64,
    /// Actors alive now (liveliness tokens).
    pub actors: usize,
    /// Success rate of the episodes that ended since the last update (`null` if none did).
    pub success_rate: Option<f64>,
    /// Mean return of those episodes.
    pub episode_return: Option<f64>,
    /// Episodes that ended since the last update.
    pub episodes: u64,
    /// Success rate of the evaluation episodes (the policy's mean action, actors'
    /// `--eval-envs`) that ended since the last update (`null` if none did): what a trained
    /// teacher does without exploration noise, the figure papers report.
    #[serde(default)]
    pub eval_success_rate: Option<f64>,
    /// Mean return of those episodes.
    #[serde(default)]
    pub eval_episode_return: Option<f64>,
    /// Evaluation episodes that ended since the last update.
    #[serde(default)]
    pub eval_episodes: u64,
    /// Mean per-step reward terms of the update's samples, by name (goal, reach, lift, move).
    pub reward_terms: std::collections::BTreeMap<String, f64>,
    /// The update's losses.
    pub losses: Losses,
    /// Mean approximate KL divergence between acting and updated policy.
    pub kl: f64,
    /// Mean policy entropy.
    pub entropy: f64,
    /// Learning rate after the update (KL-adaptive).
    pub lr: f64,
    /// Chunks dropped for being acted by weights outside the learner's window: more than the
    /// staleness limit behind, or ahead (a learner restarted from an older checkpoint).
    pub stale_chunks: u64,
    /// Messages refused (wrong schema or version, undecodable, non-finite).
    pub refused_messages: u64,
    /// Chunks dropped because their actor process's sequence number was seen already.
    /// Added in schema version 3 (absent, read as 0, in version 2's).
    #[serde(default)]
    pub duplicate_chunks: u64,
    /// Chunks that gaps in the actors' sequence numbers say the learner never took: lost on
    /// the way, dropped from its queue, or (after a resume) taken by the learner that died.
    #[serde(default)]
    pub lost_chunks: u64,
    /// Chunks taken (trained on or waiting for the next update), by actor id.
    #[serde(default)]
    pub chunks_by_actor: std::collections::BTreeMap<String, u64>,
}

/// The losses of one update (means over its minibatches).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Losses {
    /// Clipped surrogate policy loss.
    pub policy: f64,
    /// Value loss (before its coefficient).
    pub value: f64,
    /// Fraction of samples whose ratio was clipped.
    pub clip_fraction: f64,
}

impl Metrics {
    /// An empty record of this schema and version.
    pub fn new(run: &str) -> Self {
        Self { schema: SCHEMA.into(), schema_version: SCHEMA_VERSION, run: run.into(), ..Self::default() }
    }

    /// The JSON bytes.
    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("metrics serialise")
    }

    /// Reads a metrics message, refusing other schemas and versions.
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        #[derive(Deserialize)]
        struct Head {
            schema: Option<String>,
            schema_version: Option<u32>,
        }
        let head: Head =
            serde_json::from_slice(bytes).map_err(|e| MsgError::Undecodable(format!("JSON: {e}")))?;
        let found = head.schema.unwrap_or_default();
        if found != SCHEMA {
            return Err(MsgError::Foreign { expected: SCHEMA, found });
        }
        let version = head.schema_version.unwrap_or_default();
        // Version 2 differs only by lacking fields that default, so the learning curves of
        // runs written before version 3 still plot.
        if !(READABLE_SINCE..=SCHEMA_VERSION).contains(&version) {
            return Err(MsgError::Version {
                schema: SCHEMA,
                found: version.to_string(),
                expected: SCHEMA_VERSION,
            });
        }
        serde_json::from_slice(bytes).map_err(|e| MsgError::Field { schema: SCHEMA, field: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_refuses_other_versions() {
        let mut m = Metrics::new("r");
        m.updates = 4;
        m.success_rate = Some(0.5);
        assert_eq!(Metrics::decode(&m.encode()).unwrap(), m);
        m.schema_version = SCHEMA_VERSION + 1;
        assert!(matches!(Metrics::decode(&m.encode()), Err(MsgError::Version { .. })));
        assert!(matches!(Metrics::decode(b"{\"a\":1}"), Err(MsgError::Foreign { .. })));
        assert!(matches!(Metrics::decode(b"\x00\x01"), Err(MsgError::Undecodable(_))));
    }

    #[test]
    fn version_2_lines_still_read_with_the_new_counters_empty() {
        let mut m = Metrics::new("r");
        m.schema_version = 2;
        let mut v: serde_json::Value = serde_json::from_slice(&m.encode()).unwrap();
        for field in ["duplicate_chunks", "lost_chunks", "chunks_by_actor"] {
            v.as_object_mut().unwrap().remove(field);
        }
        let read = Metrics::decode(&serde_json::to_vec(&v).unwrap()).unwrap();
        assert_eq!((read.duplicate_chunks, read.chunks_by_actor.len()), (0, 0));
        m.schema_version = 1;
        assert!(matches!(Metrics::decode(&m.encode()), Err(MsgError::Version { .. })));
    }
}
