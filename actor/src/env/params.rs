//! [`EnvParams`]: every number of the grasping task, in one `Default + serde` value.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use unidex_common::env::{Goal, ObsConfig, RewardParams};
use unidex_common::sim::{SimParams, TopDownGrasp};

use super::{EnvError, FingerActions, StartCurriculum};

/// Parameters of the grasping environment (§B.2, §C.1). Lengths in metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvParams {
    /// The physics. Default: [`SimParams::default`].
    pub sim: SimParams,
    /// Reward weights and thresholds (Table 3).
    pub reward: RewardParams,
    /// Which optional observation parts exist.
    pub obs: ObsConfig,
    /// Control steps per episode. Default 200 (Table 3).
    pub episode_steps: u32,
    /// The target is this far above the object's settled position. Default 0.3 (§C.3.2).
    pub lift_height: f32,
    /// Success: the object within this distance of the target at the last step. Default 0.05.
    pub success_distance: f32,
    /// The object is dropped from this far above the table (its lowest point). Default 0.01.
    pub drop_height: f32,
    /// The object's orientation before the drop, as a quaternion (w, x, y, z) in its canonical
    /// frame; `null` (the default) draws one uniformly at random per episode. A fixed one
    /// gives every episode the same resting pose and so the same goal grasp.
    pub drop_rotation: Option<[f32; 4]>,
    /// Physics steps allowed for the object to settle at reset (not counted as episode
    /// steps). Default 600 (5 s).
    pub settle_max_steps: usize,
    /// Root commands stop moving the hand down once its root (the palm frame's origin) is this
    /// low (m): the simulated root is not stopped by the table. Default 0.015 (about a palm
    /// half-thickness plus a margin).
    pub min_root_height: f32,
    /// The hand starts this far from its goal pose (m), in the direction `approach` names,
    /// with its joints at zero. Default 0.1.
    pub hand_clearance: f32,
    /// Which way the start lies from the goal. Default [`Approach::Above`].
    pub approach: Approach,
    /// When set, each start outside the grasp lies a distance drawn uniformly between this
    /// and `hand_clearance` from the goal (m): a curriculum by mixture, whose near starts close
    /// the hand about where it will hold. Evaluation environments draw from the same range.
    /// Default `null`: always `hand_clearance`.
    pub near_clearance: Option<f32>,
    /// When set, a reverse curriculum: open starts lie at most a frontier from the goal that
    /// begins near it and moves out as the episodes started at its edge succeed, drawn between
    /// `near_clearance` (0 when unset) and the frontier. Evaluation environments draw from the
    /// curriculum's last range, `near_clearance` (or 0) to `hand_clearance`. Default `null`.
    pub curriculum: Option<StartCurriculum>,
    /// The probability that an episode starts with the hand already at its goal grasp (root
    /// and joints) instead of away from it with the joints at zero: reference-state
    /// initialisation, so that a policy meets lifting before it can reach a grasp. Episodes
    /// starting so are flagged in their statistics. Default 0.
    pub start_at_goal: f32,
    /// Weight α of the newest action in the applied one: each step applies
    /// α·action + (1 − α)·(the previous applied action), per actuator. Exploration noise is
    /// white; the paper's root is force-driven and its inertia filters such noise, while ours
    /// follows position increments and passes every jolt to the grip. α = 1 (the default)
    /// applies actions as given. The observation's previous action is the applied one.
    pub action_smoothing: f32,
    /// How finger actions become joint targets. Default [`FingerActions::Range`] (the
    /// paper's).
    pub finger_actions: FingerActions,
    /// One goal grasp for every episode (the hand root in the object's frame and the joint
    /// angles), e.g. one `unidex replay --goal-at` took from a recorded grasp; `null` (the
    /// default) builds [`EnvParams::default_goal`] per episode. A goal given to the
    /// environment itself (a proposer's) wins over both.
    pub goal: Option<Goal>,
    /// The default goal when none is given.
    pub default_goal: DefaultGoal,
    /// Canonicalise observations about z so the object–goal yaw is zero (§B.2). Default true.
    pub canonicalize: bool,
    /// Seed of all randomness (object choice, orientation, hand yaw). Default 0.
    pub seed: u64,
}

impl Default for EnvParams {
    fn default() -> Self {
        Self {
            sim: SimParams::default(),
            reward: RewardParams::default(),
            obs: ObsConfig::default(),
            episode_steps: 200,
            lift_height: 0.3,
            success_distance: 0.05,
            drop_height: 0.01,
            drop_rotation: None,
            settle_max_steps: 600,
            min_root_height: 0.015,
            hand_clearance: 0.1,
            approach: Approach::Above,
            near_clearance: None,
            curriculum: None,
            start_at_goal: 0.0,
            action_smoothing: 1.0,
            finger_actions: FingerActions::Range,
            goal: None,
            default_goal: DefaultGoal::default(),
            canonicalize: true,
            seed: 0,
        }
    }
}

impl EnvParams {
    /// Refuses values no episode can run with, naming the field (the physics' own are checked
    /// when a world is built).
    pub fn validate(&self) -> Result<(), EnvError> {
        if let Some(q) = self.drop_rotation {
            let norm = q.iter().map(|x| x * x).sum::<f32>().sqrt();
            if !norm.is_finite() || norm < 1e-6 {
                return Err(EnvError::Params(format!(
                    "drop_rotation {q:?} is not a rotation (its norm is {norm})"
                )));
            }
        }
        if let Some(near) = self.near_clearance
            && !(near >= 0.0 && near <= self.hand_clearance)
        {
            return Err(EnvError::Params(format!(
                "near_clearance {near} is not a distance in [0, hand_clearance {}]",
                self.hand_clearance
            )));
        }
        if let Some(c) = &self.curriculum {
            c.validate(self.near_clearance.unwrap_or(0.0), self.hand_clearance)?;
        }
        if !(0.0..=1.0).contains(&self.start_at_goal) {
            return Err(EnvError::Params(format!(
                "start_at_goal {} is not a probability",
                self.start_at_goal
            )));
        }
        if !(self.action_smoothing > 0.0 && self.action_smoothing <= 1.0) {
            return Err(EnvError::Params(format!(
                "action_smoothing {} is outside (0, 1]",
                self.action_smoothing
            )));
        }
        self.finger_actions.validate()
    }
}

/// Where an episode from outside the grasp starts: `hand_clearance` from the goal root, its
/// rotation the goal's, its joints at zero (the open hand).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Approach {
    /// Straight above the goal root. Right for a grasp from above (the default goal's);
    /// for a grasp from the side the open fingers come down through the object's top, and
    /// rapier's joints give way under them (BENCHMARKS, "The approach — why a grasp from
    /// above failed, …"). The default.
    #[default]
    Above,
    /// Backed away from the object: on the line from the settled object's centre through the
    /// goal root, further out. The open hand comes in along its own retreat.
    Outward,
}

impl Approach {
    /// The unit direction from the goal root position to the start, for an object whose
    /// centre is at `object` (world). `Outward` falls back to up when the goal root sits at
    /// the centre.
    pub fn direction(self, goal_root: &Vector3<f32>, object: &Vector3<f32>) -> Vector3<f32> {
        match self {
            Self::Above => Vector3::z(),
            Self::Outward => (goal_root - object).try_normalize(1e-6).unwrap_or_else(Vector3::z),
        }
    }
}

/// The goal an episode gets when none is given: the top-down squeeze of
/// [`TopDownGrasp`] over the settled object, the hand closing across the object's narrower
/// horizontal side (in one of its two senses, at random).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DefaultGoal {
    /// Finger flexion, thumb targets and root height of the squeeze (its `reach` is set per
    /// object from the two fields below).
    pub squeeze: TopDownGrasp,
    /// Distance from the hand root to the object's far edge along the fingers (m): the edge
    /// then lies under the proximal phalanges. Default 0.14.
    pub reach_to_far_edge: f32,
    /// The smallest reach (m), for wide objects. Default 0.06.
    pub min_reach: f32,
}

impl Default for DefaultGoal {
    fn default() -> Self {
        // The thumb swings further into opposition than the squeeze's own default: measured
        // on the bundled boxes and cylinders with `unidex env rollout --policy scripted`.
        let squeeze = TopDownGrasp { thumb: [1.0, 1.0, 0.1, 0.3, -0.5], ..TopDownGrasp::default() };
        Self { squeeze, reach_to_far_edge: 0.14, min_reach: 0.06 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_defaults_hold() {
        let p = EnvParams::default();
        assert_eq!((p.episode_steps, p.lift_height, p.success_distance), (200, 0.3, 0.05));
        assert_eq!((p.drop_height, p.settle_max_steps, p.hand_clearance), (0.01, 600, 0.1));
        assert!(p.canonicalize);
        assert_eq!(p.min_root_height, 0.015);
        assert_eq!(p.seed, 0);
        assert_eq!((p.default_goal.reach_to_far_edge, p.default_goal.min_reach), (0.14, 0.06));
        assert_eq!(p.drop_rotation, None);
        assert_eq!(p.action_smoothing, 1.0);
        assert_eq!(p.finger_actions, FingerActions::Range);
        assert_eq!((p.approach, p.near_clearance, &p.curriculum), (Approach::Above, None, &None));
        p.validate().unwrap();
    }

    #[test]
    fn the_outward_approach_backs_away_from_the_object_centre() {
        let (root, centre) = (Vector3::new(0.08, 0.0, 0.09), Vector3::new(0.0, 0.0, 0.05));
        let d = Approach::Outward.direction(&root, &centre);
        assert!((d - (root - centre).normalize()).norm() < 1e-6 && d.x > 0.0, "{d}");
        assert_eq!(Approach::Above.direction(&root, &centre), Vector3::z());
        assert_eq!(Approach::Outward.direction(&centre, &centre), Vector3::z(), "degenerate: up");
        let p: EnvParams = serde_json::from_str(r#"{"approach": "outward"}"#).unwrap();
        assert_eq!(p.approach, Approach::Outward);
    }

    #[test]
    fn a_near_clearance_beyond_the_clearance_is_refused_by_name() {
        for near in [-0.01, 0.2, f32::NAN] {
            let p = EnvParams { near_clearance: Some(near), ..EnvParams::default() };
            assert!(p.validate().unwrap_err().to_string().contains("near_clearance"), "{near}");
        }
        EnvParams { near_clearance: Some(0.0), ..EnvParams::default() }.validate().unwrap();
    }

    #[test]
    fn a_zero_drop_rotation_is_refused_by_name() {
        let p = EnvParams { drop_rotation: Some([0.0; 4]), ..EnvParams::default() };
        assert!(p.validate().unwrap_err().to_string().contains("drop_rotation"));
    }

    #[test]
    fn action_smoothing_outside_its_range_is_refused_by_name() {
        for alpha in [0.0, 1.5, f32::NAN] {
            let p = EnvParams { action_smoothing: alpha, ..EnvParams::default() };
            assert!(p.validate().unwrap_err().to_string().contains("action_smoothing"), "{alpha}");
        }
    }
}
