//! The unidex channels' messages (JSON) and the recording's metadata.
//!
//! Numbers are f32 written in their shortest round-trip form, so a state read back is the
//! state written, bit for bit: re-simulation compares them exactly.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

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
}

/// A pose: translation (m) and unit quaternion (w, x, y, z).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Translation (m).
    pub translation: [f32; 3],
    /// Rotation (w, x, y, z).
    pub rotation: [f32; 4],
}

/// A world's full state (the simulator's `SimState`), world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StateRecord {
    /// The hand root's pose.
    pub root: Pose,
    /// The root's linear velocity (m/s).
    pub root_linvel: [f32; 3],
    /// The root's angular velocity (rad/s).
    pub root_angvel: [f32; 3],
    /// Joint values (rad), model order.
    pub joints: Vec<f32>,
    /// Joint velocities (rad/s).
    pub joint_vel: Vec<f32>,
    /// The object's pose.
    pub object: Pose,
    /// The object's linear velocity (m/s).
    pub object_linvel: [f32; 3],
    /// The object's angular velocity (rad/s).
    pub object_angvel: [f32; 3],
}

/// The four reward terms (§B.2.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Terms {
    /// r_goal.
    pub goal: f32,
    /// r_reach.
    pub reach: f32,
    /// r_lift.
    pub lift: f32,
    /// r_move.
    #[serde(rename = "move")]
    pub moving: f32,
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
    pub state: StateRecord,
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
    pub terms: Terms,
    /// The state after the step.
    pub state: StateRecord,
}

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EpisodeEnd {
    /// The environment.
    pub env: u32,
    /// Its episode.
    pub episode: u64,
    /// Sum of rewards.
    pub episode_return: f32,
    /// Sum of each term.
    pub terms: Terms,
    /// Steps taken.
    pub length: u32,
    /// The object ended within the success distance of its target.
    pub success: bool,
    /// Final object–target distance (m).
    pub final_distance: f32,
    /// Cut short by a physics failure.
    pub sim_failure: bool,
}
