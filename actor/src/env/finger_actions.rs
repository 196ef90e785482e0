//! [`FingerActions`]: how the 18 finger actions in [−1, 1] become joint position targets.

use serde::{Deserialize, Serialize};

use super::{EnvError, HandSetup};

/// The finger half of the action space.
///
/// A position-controlled finger only squeezes where its target lies past the surface it
/// touches. A goal grasp at contact (what synthesis and `unidex replay --goal-at` produce)
/// commanded as it is holds nothing, and under [`FingerActions::Range`] the policy must find
/// the squeeze by exploration, through noise that already loses a squeezed grip (BENCHMARKS,
/// "the grasp under exploration noise"). [`FingerActions::Goal`] builds the squeeze in.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum FingerActions {
    /// The paper's (§B.2 "Action Space"): each actuator's range mapped linearly, −1 → lower
    /// limit, 1 → upper limit. The default.
    #[default]
    Range,
    /// Around the episode's goal grasp: target = goal + `press` on the flexion joints (in the
    /// direction they close, [`HandSetup::flexion`]) +
    /// `scale`·action, within the joint's range. Action 0 holds the goal grasp squeezed;
    /// −1 opens each flexion joint `scale − press` short of the goal.
    Goal {
        /// How far past the goal the flexion joints are commanded at action 0 (rad).
        press: f32,
        /// Target change per unit action (rad).
        scale: f32,
        /// Whether action 0 opens the hand while it is away from its goal. Default `null`:
        /// never, and a policy that descends with action 0 closes its fingers on the way
        /// down and lands them on the object's top (BENCHMARKS, "Why the grip never met a lift,
        /// …").
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reach: Option<Reach>,
    },
}

/// The approach built into [`FingerActions::Goal`]: what action 0 commands goes from the open
/// hand (every joint at zero, where an episode from above starts) to the squeezed goal as the
/// root comes to its goal position. It is a function of the observed root and goal, so the
/// policy still sees a Markov task; its actions add to the blend as they add to the goal.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reach {
    /// From this root–goal distance on, action 0 commands the open hand (m).
    pub open_beyond: f32,
    /// Within this distance, action 0 commands the squeezed goal; linear between (m).
    pub closed_within: f32,
}

impl Reach {
    /// How far action 0 has closed the hand, from 0 (open) to 1 (the squeezed goal), with the
    /// root `root_to_goal` metres from its goal position.
    pub fn closure(&self, root_to_goal: f32) -> f32 {
        ((self.open_beyond - root_to_goal) / (self.open_beyond - self.closed_within)).clamp(0.0, 1.0)
    }
}

impl FingerActions {
    /// Refuses a press or scale no episode can use, by name.
    pub fn validate(&self) -> Result<(), EnvError> {
        if let Self::Goal { press, scale, reach } = *self {
            if !(press.is_finite() && press >= 0.0) {
                return Err(EnvError::Params(format!("finger_actions.press {press} is not an angle ≥ 0")));
            }
            if !(scale.is_finite() && scale > 0.0) {
                return Err(EnvError::Params(format!("finger_actions.scale {scale} is not positive")));
            }
            if let Some(Reach { open_beyond, closed_within }) = reach
                && !(closed_within >= 0.0 && open_beyond > closed_within && open_beyond.is_finite())
            {
                return Err(EnvError::Params(format!(
                    "finger_actions.reach: closed_within {closed_within} and open_beyond \
                     {open_beyond} are not distances with closed_within < open_beyond"
                )));
            }
        }
        Ok(())
    }

    /// Whether action 0 opens the hand away from the goal by itself (a [`Reach`]).
    pub fn reaches(&self) -> bool {
        matches!(self, Self::Goal { reach: Some(_), .. })
    }

    /// Finger targets (rad, one per finger actuator) from `actions` (one per finger actuator,
    /// in [−1, 1]); `goal` holds the goal grasp's angle of every model joint and
    /// `root_to_goal` is the root's distance from its goal position (m).
    pub fn targets(
        &self,
        hand: &HandSetup,
        actions: &[f32],
        goal: &[f32],
        root_to_goal: f32,
        out: &mut [f32],
    ) {
        match *self {
            Self::Range => hand.finger_targets(actions, out),
            Self::Goal { press, scale, reach } => {
                let closure = reach.map_or(1.0, |r| r.closure(root_to_goal));
                for (k, (o, &a)) in out.iter_mut().zip(actions).enumerate() {
                    let (lo, hi) = hand.finger_ranges[k];
                    *o = (closure * squeezed(hand, k, goal, press) + scale * a).clamp(lo, hi);
                }
            }
        }
    }

    /// The inverse of [`FingerActions::targets`]: the finger actions that command each
    /// actuated joint to its value in `joints` (one per model joint), clamped to [−1, 1].
    pub fn actions(
        &self,
        hand: &HandSetup,
        joints: &[f32],
        goal: &[f32],
        root_to_goal: f32,
        out: &mut [f32],
    ) {
        match *self {
            Self::Range => hand.finger_actions(joints, out),
            Self::Goal { press, scale, reach } => {
                let closure = reach.map_or(1.0, |r| r.closure(root_to_goal));
                for (k, (o, &j)) in out.iter_mut().zip(hand.actuation.finger_joints()).enumerate() {
                    *o = ((joints[j] - closure * squeezed(hand, k, goal, press)) / scale).clamp(-1.0, 1.0);
                }
            }
        }
    }

    /// The finger actions that hold `goal` with the root at it: its angles under
    /// [`FingerActions::Range`], its squeeze (all zero) under [`FingerActions::Goal`].
    pub fn hold(&self, hand: &HandSetup, goal: &[f32], out: &mut [f32]) {
        match self {
            Self::Range => hand.finger_actions(goal, out),
            Self::Goal { .. } => out.fill(0.0),
        }
    }
}

/// Finger actuator `k`'s target at action 0 under [`FingerActions::Goal`] at the goal: its
/// joint's goal angle, `press` further on a flexion joint.
fn squeezed(hand: &HandSetup, k: usize, goal: &[f32], press: f32) -> f32 {
    let goal = goal[hand.actuation.finger_joints()[k]];
    goal + press * hand.flexion[k]
}

#[cfg(test)]
mod tests {
    use unidex_common::env::ObsConfig;

    use super::*;

    fn setup() -> (HandSetup, Vec<f32>) {
        let hand = HandSetup::shadow_hand(&ObsConfig::default()).unwrap();
        // A grasp halfway into every joint's range.
        let goal = hand.model.joints.iter().map(|j| (0.5 * (j.lower + j.upper)) as f32).collect();
        (hand, goal)
    }

    #[test]
    fn zero_actions_hold_the_goal_squeezed_on_the_flexion_joints_only() {
        let (hand, goal) = setup();
        let mapping = FingerActions::Goal { press: 0.3, scale: 1.0, reach: None };
        let n = hand.actuation.finger_count();
        let mut targets = vec![0.0; n];
        mapping.targets(&hand, &vec![0.0; n], &goal, 0.0, &mut targets);
        let closing: Vec<f32> = hand.flexion.iter().copied().filter(|&f| f != 0.0).collect();
        assert_eq!(
            closing,
            [1.0; 9].iter().copied().chain([-1.0]).collect::<Vec<_>>(),
            "J2, J1 of each finger, THJ3; THJ0 bends the other way"
        );
        for (k, &j) in hand.actuation.finger_joints().iter().enumerate() {
            let expected = goal[j] + 0.3 * hand.flexion[k];
            let (lo, hi) = hand.finger_ranges[k];
            assert!((targets[k] - expected.clamp(lo, hi)).abs() < 1e-6, "actuator {k}");
        }
        let mut hold = vec![1.0; n];
        mapping.hold(&hand, &goal, &mut hold);
        assert!(hold.iter().all(|&a| a == 0.0));
    }

    #[test]
    fn actions_invert_targets_inside_the_range() {
        let (hand, goal) = setup();
        let n = hand.actuation.finger_count();
        let actions: Vec<f32> = (0..n).map(|k| 0.1 * (k % 5) as f32 - 0.2).collect();
        let reach = Some(Reach { open_beyond: 0.04, closed_within: 0.01 });
        for mapping in [
            FingerActions::Range,
            FingerActions::Goal { press: 0.1, scale: 0.3, reach: None },
            FingerActions::Goal { press: 0.1, scale: 0.3, reach },
        ] {
            let mut targets = vec![0.0; n];
            mapping.targets(&hand, &actions, &goal, 0.02, &mut targets);
            let mut joints = goal.clone();
            for (&j, &t) in hand.actuation.finger_joints().iter().zip(&targets) {
                joints[j] = t;
            }
            let mut back = vec![0.0; n];
            mapping.actions(&hand, &joints, &goal, 0.02, &mut back);
            for (k, (b, a)) in back.iter().zip(&actions).enumerate() {
                assert!((b - a).abs() < 1e-5, "{mapping:?} actuator {k}: {b} != {a}");
            }
        }
    }

    #[test]
    fn with_a_reach_action_zero_opens_the_hand_away_from_the_goal_and_squeezes_at_it() {
        let (hand, goal) = setup();
        let n = hand.actuation.finger_count();
        let reach = Reach { open_beyond: 0.04, closed_within: 0.01 };
        let mapping = FingerActions::Goal { press: 0.3, scale: 1.0, reach: Some(reach) };
        let without = FingerActions::Goal { press: 0.3, scale: 1.0, reach: None };
        let targets = |m: &FingerActions, d: f32| {
            let mut t = vec![0.0; n];
            m.targets(&hand, &vec![0.0; n], &goal, d, &mut t);
            t
        };
        assert!(targets(&mapping, 0.04).iter().chain(&targets(&mapping, 0.5)).all(|&t| t == 0.0), "open");
        assert_eq!(targets(&mapping, 0.01), targets(&without, 0.0), "squeezed within closed_within");
        assert_eq!(targets(&mapping, 0.0), targets(&without, 0.0));
        let (near, mid, far) = (targets(&mapping, 0.015), targets(&mapping, 0.025), targets(&mapping, 0.035));
        for k in 0..n {
            let squeezed = targets(&without, 0.0)[k];
            assert!((mid[k] - 0.5 * squeezed).abs() < 1e-6, "actuator {k}: halfway at the midpoint");
            assert!(
                near[k].abs() >= mid[k].abs() && mid[k].abs() >= far[k].abs(),
                "actuator {k} closes on the way in"
            );
        }
        assert!(mapping.reaches() && !without.reaches() && !FingerActions::Range.reaches());
    }

    #[test]
    fn targets_stay_inside_the_joint_ranges() {
        let (hand, goal) = setup();
        let n = hand.actuation.finger_count();
        let mapping = FingerActions::Goal { press: 0.5, scale: 2.0, reach: None };
        for a in [-1.0, 1.0] {
            let mut targets = vec![0.0; n];
            mapping.targets(&hand, &vec![a; n], &goal, 0.0, &mut targets);
            for (k, t) in targets.iter().enumerate() {
                let (lo, hi) = hand.finger_ranges[k];
                assert!((lo..=hi).contains(t), "actuator {k}: {t} outside [{lo}, {hi}]");
            }
        }
    }

    #[test]
    fn a_bad_press_or_scale_is_refused_by_name() {
        for (mapping, name) in [
            (FingerActions::Goal { press: -0.1, scale: 1.0, reach: None }, "press"),
            (FingerActions::Goal { press: 0.1, scale: 0.0, reach: None }, "scale"),
            (FingerActions::Goal { press: f32::NAN, scale: 1.0, reach: None }, "press"),
        ] {
            let e = mapping.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{mapping:?}: {e}");
        }
        for (open_beyond, closed_within) in [(0.01, 0.01), (0.01, 0.02), (0.04, -0.01), (f32::INFINITY, 0.0)]
        {
            let mapping = FingerActions::Goal {
                press: 0.1,
                scale: 1.0,
                reach: Some(Reach { open_beyond, closed_within }),
            };
            let e = mapping.validate().unwrap_err().to_string();
            assert!(e.contains("finger_actions.reach"), "{mapping:?}: {e}");
        }
        FingerActions::Goal { press: 0.4, scale: 1.0, reach: None }.validate().unwrap();
        FingerActions::Range.validate().unwrap();
    }

    #[test]
    fn the_task_file_form_parses() {
        let m: FingerActions =
            serde_json::from_str(r#"{"mode": "goal", "press": 0.4, "scale": 1.0}"#).unwrap();
        assert_eq!(m, FingerActions::Goal { press: 0.4, scale: 1.0, reach: None });
        assert!(serde_json::from_str::<FingerActions>(r#"{"mode": "goal", "press": 0.4}"#).is_err());
        let m: FingerActions = serde_json::from_str(
            r#"{"mode": "goal", "press": 0.4, "scale": 1.0, "reach": {"open_beyond": 0.04, "closed_within": 0.01}}"#,
        )
        .unwrap();
        assert_eq!(m.clone(), serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap());
        assert!(m.reaches());
    }
}
