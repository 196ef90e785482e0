//! [`goal_at`]: a recorded hand state taken as a goal grasp — how a grasp the physics is known
//! to hold (a scripted or learned policy's, at the step it holds the object) becomes the fixed
//! goal of a task (`EnvParams::goal`).

use unidex_common::env::Goal;
use unidex_common::record::{EpisodeStart, Recording, StepRecord, Topic};

use super::ResimError;

/// The hand at step `step` (1-based, as recorded) of episode `episode` (0-based, in recording
/// order) as a goal: its root pose in the object's frame at that step, and its joints.
pub fn goal_at(rec: &Recording, episode: usize, step: u32) -> Result<Goal, ResimError> {
    let path = rec.path().display().to_string();
    let starts: Vec<EpisodeStart> = rec.decode_all(Topic::EpisodeStart)?;
    let start = starts.get(episode).ok_or_else(|| ResimError::Setup {
        path: path.clone(),
        reason: format!("no episode {episode}: the recording has {}", starts.len()),
    })?;
    for m in rec.messages()? {
        let m = m?;
        if m.topic != Topic::Step.name() {
            continue;
        }
        let s: StepRecord = rec.decode(&m)?;
        if (s.env, s.episode, s.step) == (start.env, start.episode, step) {
            let root_in_object = s.state.object.inverse() * s.state.root;
            return Ok(Goal { root_in_object, joints: s.state.joints });
        }
    }
    Err(ResimError::Setup { path, reason: format!("episode {episode} has no step {step}") })
}
