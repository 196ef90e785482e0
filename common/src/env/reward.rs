//! The goal-conditioned reward of §B.2.1: r = r_goal + r_reach + r_lift + r_move
//! (equations 2–7), each term reported on its own.
//!
//! The paper leaves three thresholds open; ours, and why:
//! - λ_f1 = 0.05 m on the *mean* distance between the hand's link origins and the goal's (in
//!   the object frame, ω_g,j = 1/J): the hand is within a few centimetres of its goal grasp.
//! - λ_f2 = 0.6 m on the *sum* of the five fingertip–object-centre distances: 12 cm a finger on
//!   average, which a closed hand on a 6–15 cm object meets and an open hand above it does not.
//! - λ_0 = 0.05 m, the success radius (§C.3.2): lifting pays until the object is at its target;
//!   the move bonus pays inside it.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

/// Reward weights (Table 3) and thresholds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RewardParams {
    /// ω_g,q: weight of the L1 joint-angle distance to the goal. Default 0.1.
    pub goal_joints: f32,
    /// ω_g,t: weight of the root translation distance to the goal (per m). Default 0.6.
    pub goal_translation: f32,
    /// ω_g,R: weight of the root rotation distance to the goal (per rad). Default 0.1.
    pub goal_rotation: f32,
    /// ω_r: weight of the summed fingertip–object distance (per m). Default 0.5.
    pub reach: f32,
    /// ω_l: lift reward scale. Default 0.1.
    pub lift: f32,
    /// ω_m: weight of the object–target distance (per m). Default 2.
    pub moving: f32,
    /// ω_b: sharpness of the bonus near the target (per m). Default 10.
    pub bonus: f32,
    /// λ_f1: mean link-origin distance to the goal grasp below which lifting may pay (m).
    /// Default 0.05.
    pub lift_goal_distance: f32,
    /// λ_f2: summed fingertip–object distance below which lifting may pay (m). Default 0.6.
    pub lift_reach_distance: f32,
    /// λ_0: object–target distance inside which the move bonus pays and lifting stops (m).
    /// Default 0.05.
    pub target_distance: f32,
    /// Whether there is a goal: false drops r_goal and the goal condition of the lift flag
    /// (the non-goal-conditioned variant). Default true.
    pub goal_conditioned: bool,
}

impl Default for RewardParams {
    fn default() -> Self {
        Self {
            goal_joints: 0.1,
            goal_translation: 0.6,
            goal_rotation: 0.1,
            reach: 0.5,
            lift: 0.1,
            moving: 2.0,
            bonus: 10.0,
            lift_goal_distance: 0.05,
            lift_reach_distance: 0.6,
            target_distance: 0.05,
            goal_conditioned: true,
        }
    }
}

/// What the reward looks at, for one environment at one step.
#[derive(Clone, Debug)]
pub struct RewardInputs<'a> {
    /// Current joint angles q (rad).
    pub joints: &'a [f32],
    /// Goal joint angles q^g (rad).
    pub goal_joints: &'a [f32],
    /// Hand root pose in the object frame.
    pub root_in_object: Isometry3<f32>,
    /// Goal hand root pose in the object frame.
    pub goal_root_in_object: Isometry3<f32>,
    /// The hand's link origins in the object frame.
    pub links_in_object: &'a [Point3<f32>],
    /// The goal grasp's link origins in the object frame.
    pub goal_links_in_object: &'a [Point3<f32>],
    /// Fingertip positions (world).
    pub fingertips: &'a [Point3<f32>],
    /// Object position (world).
    pub object: Point3<f32>,
    /// Target position: 0.3 m above the object's start (world).
    pub target: Point3<f32>,
    /// a_z: the root's z-force command in [−1, 1].
    pub root_force_z: f32,
}

/// The four reward terms of one step (or their sums over an episode). The one definition of
/// the terms: every message, recording and report names them as [`RewardTerms::NAMES`] does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RewardTerms {
    /// r_goal (eq. 2).
    pub goal: f32,
    /// r_reach (eq. 4).
    pub reach: f32,
    /// r_lift (eq. 5).
    pub lift: f32,
    /// r_move (eq. 6).
    #[serde(rename = "move")]
    pub moving: f32,
}

impl RewardTerms {
    /// r (eq. 7).
    pub fn total(&self) -> f32 {
        self.goal + self.reach + self.lift + self.moving
    }

    /// The term names, in the order of [`RewardTerms::values`].
    pub const NAMES: [&'static str; 4] = ["goal", "reach", "lift", "move"];

    /// The terms as an array, in the order of [`RewardTerms::NAMES`].
    pub fn values(&self) -> [f32; 4] {
        [self.goal, self.reach, self.lift, self.moving]
    }
}

impl std::ops::AddAssign for RewardTerms {
    /// Term-wise sum, for episode totals.
    fn add_assign(&mut self, other: Self) {
        self.goal += other.goal;
        self.reach += other.reach;
        self.lift += other.lift;
        self.moving += other.moving;
    }
}

/// Equations 2–7.
pub fn reward_terms(x: &RewardInputs<'_>, p: &RewardParams) -> RewardTerms {
    let reach_sum: f32 = x.fingertips.iter().map(|f| (f - x.object).norm()).sum();
    let d_obj = (x.object - x.target).norm();

    let goal = if p.goal_conditioned {
        let dq: f32 = x.joints.iter().zip(x.goal_joints).map(|(q, g)| (q - g).abs()).sum();
        let dt = (x.root_in_object.translation.vector - x.goal_root_in_object.translation.vector).norm();
        // Eq. 3: the angle of M_obj · M_gᵀ.
        let rot = x.root_in_object.rotation * x.goal_root_in_object.rotation.inverse();
        -p.goal_joints * dq - p.goal_translation * dt - p.goal_rotation * rot.angle()
    } else {
        0.0
    };

    let near_goal = !p.goal_conditioned || {
        let n = x.links_in_object.len().max(1) as f32;
        let mean: f32 =
            x.links_in_object.iter().zip(x.goal_links_in_object).map(|(a, b)| (a - b).norm()).sum::<f32>()
                / n;
        mean < p.lift_goal_distance
    };
    let lift_ready = near_goal && reach_sum < p.lift_reach_distance && d_obj > p.target_distance;
    let lift = if lift_ready { p.lift * (1.0 + x.root_force_z) } else { 0.0 };

    let moving = if d_obj < p.target_distance {
        -p.moving * d_obj + 1.0 / (1.0 + p.bonus * d_obj)
    } else {
        -p.moving * d_obj
    };

    RewardTerms { goal, reach: -p.reach * reach_sum, lift, moving }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;

    #[test]
    fn documented_defaults_are_table_3() {
        let p = RewardParams::default();
        assert_eq!((p.goal_joints, p.goal_translation, p.goal_rotation), (0.1, 0.6, 0.1));
        assert_eq!((p.reach, p.lift, p.moving, p.bonus), (0.5, 0.1, 2.0, 10.0));
        assert_eq!((p.lift_goal_distance, p.lift_reach_distance, p.target_distance), (0.05, 0.6, 0.05));
        assert!(p.goal_conditioned);
    }

    fn inputs<'a>(
        joints: &'a [f32],
        goal: &'a [f32],
        links: &'a [Point3<f32>],
        tips: &'a [Point3<f32>],
        object: Point3<f32>,
    ) -> RewardInputs<'a> {
        RewardInputs {
            joints,
            goal_joints: goal,
            root_in_object: Isometry3::identity(),
            goal_root_in_object: Isometry3::identity(),
            links_in_object: links,
            goal_links_in_object: links,
            fingertips: tips,
            object,
            target: Point3::new(0.0, 0.0, 0.3),
            root_force_z: 0.5,
        }
    }

    #[test]
    fn each_term_follows_its_equation() {
        let p = RewardParams::default();
        let links = [Point3::origin(); 3];
        let tips = [Point3::new(0.1, 0.0, 0.0); 5];
        let (q, g) = ([0.1f32, 0.2], [0.0f32, 0.0]);
        let mut x = inputs(&q, &g, &links, &tips, Point3::origin());
        x.root_in_object = Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
        );
        let r = reward_terms(&x, &p);
        assert!((r.goal - (-0.1 * 0.3 - 0.6 * 0.1 - 0.1 * 0.5)).abs() < 1e-6, "{r:?}");
        assert!((r.reach - (-0.5 * 0.5)).abs() < 1e-6);
        // At rest on the table, 0.3 m below the target: near goal, fingers close → lift pays.
        assert!((r.lift - 0.1 * 1.5).abs() < 1e-6);
        assert!((r.moving - (-2.0 * 0.3)).abs() < 1e-6);
        assert!((r.total() - (r.goal + r.reach + r.lift + r.moving)).abs() < 1e-6);
    }

    #[test]
    fn lifting_needs_all_three_conditions_and_the_bonus_pays_at_the_target() {
        let p = RewardParams::default();
        let links = [Point3::origin(); 3];
        let far = [Point3::new(0.2, 0.0, 0.0); 5]; // Σ = 1.0 m > λ_f2
        let (q, g) = ([0.0f32], [0.0f32]);
        assert_eq!(reward_terms(&inputs(&q, &g, &links, &far, Point3::origin()), &p).lift, 0.0);
        let near = [Point3::new(0.0, 0.0, 0.29); 5];
        let at_target = Point3::new(0.0, 0.0, 0.29);
        let r = reward_terms(&inputs(&q, &g, &links, &near, at_target), &p);
        assert_eq!(r.lift, 0.0, "no lifting reward once at the target");
        assert!((r.moving - (-2.0 * 0.01 + 1.0 / (1.0 + 0.1))).abs() < 1e-5);
        let moved = [Point3::new(0.06, 0.0, 0.0); 3];
        let tips = [Point3::origin(); 5];
        let mut x = inputs(&q, &g, &moved, &tips, Point3::origin());
        x.goal_links_in_object = &links;
        assert_eq!(reward_terms(&x, &p).lift, 0.0, "6 cm from the goal grasp: no lift");
        let free = RewardParams { goal_conditioned: false, ..p };
        let r = reward_terms(&x, &free);
        assert!(r.lift > 0.0 && r.goal == 0.0, "without a goal only reach and height gate lifting");
    }
}
