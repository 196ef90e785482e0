//! What the grasping environment means, independent of the simulator that runs it: the
//! observation layout, the reward terms and the grasp goal. The actor's environments fill
//! these; the learner and any analysis read them — one definition for both.
//!
//! - [`obs`]: [`ObsLayout`], every observation field's offset, named once.
//! - [`reward`]: [`RewardParams`] (Table 3) and [`reward_terms`] (equations 2–7).
//! - [`goal`]: [`Goal`], a hand root pose in the object frame plus joint angles.
//! - [`episode`]: [`EpisodeStats`], one finished episode.

pub mod episode;
pub mod goal;
pub mod obs;
pub mod reward;

pub use episode::EpisodeStats;
pub use goal::Goal;
pub use obs::{ObsConfig, ObsField, ObsLayout};
pub use reward::{RewardInputs, RewardParams, RewardTerms, reward_terms};
