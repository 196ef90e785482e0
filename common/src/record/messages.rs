//! The unidex channels' messages (JSON) and the recording's metadata.
//!
//! Numbers are f32 written in their shortest round-trip form, so a state read back is the
//! state written, bit for bit: re-simulation compares them exactly.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::env::{EpisodeStats, RewardTerms};
use crate::sim::SimState;

/// What the `unidex.recording` metadata record says about a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RecordingInfo {
    /// The recording layout version ([`super::RECORDING_VERSION`]).
    pub recording_version: u32,
    /// The unidex version that wrote it.
    pub unidex_version: String,
    /// What wrote it, e.g. `unidex env rollout` or `unidex record --run r1`.
    pub source: String,
    /// The environments' setup, when the file holds episodes (what re-simulation rebuilds).
    pub env: Option<EnvSetup>,
}

impl RecordingInfo {
    /// The info this build writes: its layout version and unidex version, `source` and `env`.
    #[must_use]
    pub fn new(source: &str, env: Option<EnvSetup>) -> Self {
        Self {
            recording_version: super::RECORDING_VERSION,
            unidex_version: env!("CARGO_PKG_VERSION").to_owned(),
            source: source.to_owned(),
            env,
        }
    }
}

/// Everything an episode depends on besides its start record and its actions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EnvSetup {
    /// The environment parameters (the actor's `EnvParams`, all fields).
    pub params: serde_json::Value,
    /// The hand: `shadow_hand` (bundled).
    pub hand: String,
    /// The object set's manifest file; `None`: the bundled procedural set.
    pub manifest: Option<String>,
    /// The object pool's ids, in pool order (an episode's `object_index` points here).
    pub objects: Vec<String>,
    /// Seconds per control step (message times advance by this).
    pub control_dt: f32,
    /// The [`PHYSICS_VERSION`](crate::sim::PHYSICS_VERSION) that simulated the episodes.
    /// Absent from recordings made before it was written.
    #[serde(default)]
    pub physics_version: Option<u32>,
}

/// A pose: translation (m) and unit quaternion (w, x, y, z).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Translation (m).
    pub translation: [f32; 3],
    /// Rotation (w, x, y, z).
    pub rotation: [f32; 4],
}

impl From<&Isometry3<f32>> for Pose {
    fn from(iso: &Isometry3<f32>) -> Self {
        let q = iso.rotation.quaternion();
        Self { translation: iso.translation.vector.into(), rotation: [q.w, q.i, q.j, q.k] }
    }
}

impl From<&Pose> for Isometry3<f32> {
    /// The rotation as written, unnormalised: a pose read back is the pose written, bit for bit.
    fn from(p: &Pose) -> Self {
        let [w, x, y, z] = p.rotation;
        Isometry3::from_parts(
            Translation3::from(p.translation),
            UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z)),
        )
    }
}

/// `#[serde(with = "as_pose")]`: an isometry written as a [`Pose`].
pub(crate) mod as_pose {
    use nalgebra::Isometry3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::Pose;

    pub(crate) fn serialize<S: Serializer>(iso: &Isometry3<f32>, s: S) -> Result<S::Ok, S::Error> {
        Pose::from(iso).serialize(s)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Isometry3<f32>, D::Error> {
        Ok(Isometry3::from(&Pose::deserialize(d)?))
    }
}

/// Where an episode begins: enough to re-run it from scratch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EpisodeStart {
    /// The environment's index in its vector.
    pub env: u32,
    /// The episode's number within that environment (from 0).
    pub episode: u64,
    /// The environment's seed ([`EnvSetup::params`]' `seed`) ...
    pub seed: u64,
    /// ... its generator stream ...
    pub stream: u64,
    /// ... and the generator's word position at the reset (a decimal u128).
    pub rng_word_pos: String,
    /// The object's id.
    pub object: String,
    /// Its index in [`EnvSetup::objects`].
    pub object_index: u32,
    /// The goal grasp given to the environment, if one overrode the default: root pose in the
    /// object frame and 22 joint angles.
    pub goal: Option<(Pose, Vec<f32>)>,
    /// The start curriculum's frontier at the reset (m), when the task has one: the start
    /// distance was drawn under it. Absent in recordings without a curriculum.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_limit: Option<f32>,
    /// The state after the reset (object settled, hand above it).
    pub state: SimState,
}

/// One control step of one environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StepRecord {
    /// The environment.
    pub env: u32,
    /// Its episode.
    pub episode: u64,
    /// Steps taken in the episode, this one included (1 at the first step).
    pub step: u32,
    /// The action as given to the environment (one value per actuator, canonical frame).
    pub action: Vec<f32>,
    /// The reward.
    pub reward: f32,
    /// Its terms.
    pub terms: RewardTerms,
    /// The state after the step.
    pub state: SimState,
}

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EpisodeEnd {
    /// The environment.
    pub env: u32,
    /// Its episode.
    pub episode: u64,
    /// Its return, terms, length and outcome.
    #[serde(flatten)]
    pub stats: EpisodeStats,
}
