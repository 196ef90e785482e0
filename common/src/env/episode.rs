//! [`EpisodeStats`]: one finished episode, as every reader of it sees it — the environment
//! that played it, the rollout chunk that carries it to the learner, and a recording.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::RewardTerms;

/// Summary of one finished episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EpisodeStats {
    /// Sum of rewards.
    pub episode_return: f32,
    /// Sum of each reward term.
    pub terms: RewardTerms,
    /// Control steps taken.
    pub length: u32,
    /// The object ended within the success distance of its target (§C.3.2).
    pub success: bool,
    /// Final object–target distance (m).
    pub final_distance: f32,
    /// The episode was cut short because the physics went non-finite.
    pub sim_failure: bool,
    /// The episode began with the hand at its goal grasp (`EnvParams::start_at_goal`).
    /// Absent from recordings made before it was written: false.
    #[serde(default)]
    pub started_at_goal: bool,
    /// How far from its goal pose the hand began (m; 0 at the goal grasp). Absent from
    /// recordings made before it was written: 0.
    #[serde(default)]
    pub start_clearance: f32,
    /// Largest distance a hand joint's two anchor points came apart in the episode, after any
    /// control step (m; 0 in reduced coordinates). Absent from recordings made before it was
    /// written: 0.
    #[serde(default)]
    pub max_joint_separation: f32,
    /// Largest excursion of a hand joint past its limit in the episode (rad or m). Absent from
    /// recordings made before it was written: 0.
    #[serde(default)]
    pub max_limit_excess: f32,
    /// The object's index in the environment's object pool (`ObjectPool` order). Absent from
    /// recordings made before it was written: 0.
    #[serde(default)]
    pub object_index: u32,
}

impl EpisodeStats {
    /// The mean of each reward term's episode sum over `episodes` (zeros when there are none).
    #[must_use]
    pub fn mean_terms(episodes: &[Self]) -> RewardTerms {
        let mut sum = RewardTerms::default();
        for e in episodes {
            sum += e.terms;
        }
        let n = episodes.len().max(1) as f32;
        let [goal, reach, lift, moving] = sum.values().map(|v| v / n);
        RewardTerms { goal, reach, lift, moving }
    }
}
