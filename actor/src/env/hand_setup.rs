//! Everything about the hand an environment needs, built once per process and shared.

use nalgebra::Isometry3;
use unidex_common::env::{ObsConfig, ObsLayout};
use unidex_common::hand::{Actuation, HandModel, HandPoints, Kinematics};
use unidex_common::policy::PolicyDims;

use super::EnvError;

/// The hand model with its actuation, kinematics, points and the observation layout.
#[derive(Clone, Debug)]
pub struct HandSetup {
    /// The hand.
    pub model: HandModel,
    /// Its 24 actuators and the coupling.
    pub actuation: Actuation,
    /// Forward kinematics for fingertips and link origins.
    pub kinematics: Kinematics<f32>,
    /// Fingertips and other point sets.
    pub points: HandPoints,
    /// The observation layout for this hand.
    pub layout: ObsLayout,
    /// Range (rad) of each finger actuator's joint, in actuator order.
    pub finger_ranges: Vec<(f32, f32)>,
    /// The direction each finger actuator's joint closes in: ±1 for a flexion joint, one that
    /// bends one way only (a limit at 0) through at least a radian, 0 for the others. On the
    /// ShadowHand: +1 for the fingers' J2 and J1 (J0 follows J1) and THJ3, −1 for THJ0; 0 for
    /// the abduction and rotation joints and the little finger's metacarpal.
    pub flexion: Vec<f32>,
}

impl HandSetup {
    /// The bundled ShadowHand with the given observation config.
    pub fn shadow_hand(obs: &ObsConfig) -> Result<Self, EnvError> {
        let model = HandModel::shadow_hand();
        let points = HandPoints::shadow_hand(&model)?;
        Self::new(model, points, obs)
    }

    /// Any hand with fingertips.
    pub fn new(model: HandModel, points: HandPoints, obs: &ObsConfig) -> Result<Self, EnvError> {
        if points.fingertips.is_empty() {
            return Err(EnvError::NoFingertips);
        }
        let actuation = Actuation::new(&model);
        let finger_ranges: Vec<(f32, f32)> = actuation
            .finger_joints()
            .iter()
            .map(|&j| (model.joints[j].lower as f32, model.joints[j].upper as f32))
            .collect();
        let flexion = finger_ranges
            .iter()
            .map(|&(lo, hi)| match (lo.abs() < 1e-6 && hi >= 1.0, hi.abs() < 1e-6 && lo <= -1.0) {
                (true, _) => 1.0,
                (_, true) => -1.0,
                _ => 0.0,
            })
            .collect();
        let layout = ObsLayout::new(model.dof(), actuation.len(), points.fingertips.len(), obs);
        Ok(Self {
            kinematics: Kinematics::new(&model),
            actuation,
            points,
            layout,
            finger_ranges,
            flexion,
            model,
        })
    }

    /// Number of actuators (the action length).
    pub fn action_len(&self) -> usize {
        self.actuation.len()
    }

    /// The widths a policy for this hand reads and writes: the observation vector (the
    /// object's cloud goes through the PointNet beside it) and one action per actuator.
    pub fn policy_dims(&self) -> PolicyDims {
        PolicyDims { state: self.layout.len(), action: self.action_len() }
    }

    /// Finger position targets (rad) from finger actions in [−1, 1]: the actuator range mapped
    /// linearly, −1 → lower limit, 1 → upper limit.
    pub fn finger_targets(&self, actions: &[f32], out: &mut [f32]) {
        for ((o, &a), &(lo, hi)) in out.iter_mut().zip(actions).zip(&self.finger_ranges) {
            *o = lo + (a + 1.0) * 0.5 * (hi - lo);
        }
    }

    /// The inverse of [`HandSetup::finger_targets`]: finger actions that command each
    /// actuated joint to its value in `joints` (one per model joint, rad), clamped to [−1, 1].
    pub fn finger_actions(&self, joints: &[f32], out: &mut [f32]) {
        let actuated = self.actuation.finger_joints().iter().zip(&self.finger_ranges);
        for (o, (&j, &(lo, hi))) in out.iter_mut().zip(actuated) {
            *o = (2.0 * (joints[j] - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0);
        }
    }

    /// World poses of every link for a root pose and joint values.
    pub fn link_poses(&self, root: &Isometry3<f32>, joints: &[f32], out: &mut [Isometry3<f32>]) {
        self.kinematics.forward(root, joints, out).expect("the simulator reports one value per joint");
    }
}
