//! A scripted grasp policy: descend onto the goal pose, close the fingers to the goal's joint
//! angles, lift the object to its target. It reads only the observation (canonical frame) and
//! the episode step, as a learned policy would; with the default goal (the top-down squeeze of
//! [`unidex_common::sim::TopDownGrasp`]) it is the proof that the physics can grasp.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use unidex_common::env::ObsField;

use super::{EnvParams, FingerActions, HandSetup};

/// How far the script raises the hand per control step while lifting (m).
const LIFT_PER_STEP: f32 = 0.004;

/// The script's phases (control steps) and speeds, and per-env memory.
#[derive(Clone, Debug)]
pub struct ScriptedGrasp {
    /// Steps spent reaching the goal pose from above.
    pub approach_steps: u32,
    /// Steps spent closing the fingers there.
    pub close_steps: u32,
    /// Root z command while lifting (in [0, 1]). Default: 4 mm per control step (0.24 m/s)
    /// at the simulator's root step, or full speed where that is slower.
    pub lift_command: f32,
    /// How far past the goal the flexion joints are driven while closing and lifting (rad,
    /// along [`HandSetup::flexion`]). Default 0: the default goal has its squeeze built in; a
    /// synthesised grasp only touches, and its fingers must press to hold.
    pub squeeze: f32,
    translation_step: f32,
    rotation_step: f32,
    lift_height: f32,
    finger_actions: FingerActions,
    /// Per env: the object's height at the first step (its target is `lift_height` above).
    start_z: Vec<f32>,
    /// Joint angles of the open hand (all zero).
    open: Vec<f32>,
    /// The goal's joint angles with the squeeze (scratch).
    squeezed: Vec<f32>,
}

impl ScriptedGrasp {
    /// A script for `envs` environments of this hand with these parameters.
    pub fn new(hand: &HandSetup, params: &EnvParams, envs: usize) -> Self {
        Self {
            approach_steps: 40,
            close_steps: 50,
            lift_command: (LIFT_PER_STEP / params.sim.root_translation_step).min(1.0),
            squeeze: 0.0,
            translation_step: params.sim.root_translation_step,
            rotation_step: params.sim.root_rotation_step,
            lift_height: params.lift_height,
            finger_actions: params.finger_actions.clone(),
            start_z: vec![0.0; envs],
            open: vec![0.0; hand.model.dof()],
            squeezed: vec![0.0; hand.model.dof()],
        }
    }

    /// The action (one value per actuator) for env `env` at episode step `step`.
    pub fn act(&mut self, env: usize, step: u32, obs: &[f32], hand: &HandSetup, out: &mut [f32]) {
        let read = |f: ObsField| &obs[hand.layout.range(f)];
        let vector = |f: ObsField| Vector3::from_column_slice(read(f));
        let rotation = |f: ObsField| {
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(
                read(f),
            )))
        };
        let object_pos = vector(ObsField::ObjectPos);
        if step == 0 {
            self.start_z[env] = object_pos.z;
        }
        let o = read(ObsField::ObjectRot);
        let object_rot = UnitQuaternion::from_quaternion(Quaternion::new(o[0], o[1], o[2], o[3]));
        let root_pos = vector(ObsField::RootPos);
        let root_rot = rotation(ObsField::RootRot);
        let goal_pos = object_rot * vector(ObsField::GoalRootPos) + object_pos;
        let goal_rot = object_rot * rotation(ObsField::GoalRootRot);
        let goal_joints = read(ObsField::GoalJoints);

        // While closing the root holds still: the goal lives in the object frame, and chasing
        // an object the fingers nudge would drag the hand along.
        let closing = step >= self.approach_steps;
        let lifting = step >= self.approach_steps + self.close_steps;
        let mut root = [0.0f32; 6];
        if lifting {
            // Hold the grasp; raise until the object (not the palm) is at its target height.
            let missing = self.lift_height - (object_pos.z - self.start_z[env]);
            root[2] = (missing / self.translation_step).clamp(0.0, self.lift_command);
        } else if !closing {
            let dt = (goal_pos - root_pos) / self.translation_step;
            let dr = (goal_rot * root_rot.inverse()).scaled_axis() / self.rotation_step;
            for (o, v) in root.iter_mut().zip(dt.iter().chain(dr.iter())) {
                *o = v.clamp(-1.0, 1.0);
            }
        }
        out[..6].copy_from_slice(&root);
        // A mapping with a reach opens and closes the hand by itself as the root comes in.
        if closing || self.finger_actions.reaches() {
            self.squeezed.copy_from_slice(goal_joints);
            for (&j, sign) in hand.actuation.finger_joints().iter().zip(&hand.flexion) {
                self.squeezed[j] += self.squeeze * sign;
            }
            self.finger_actions.hold(hand, &self.squeezed, &mut out[6..]);
        } else {
            let root_to_goal = (goal_pos - root_pos).norm();
            self.finger_actions.actions(hand, &self.open, goal_joints, root_to_goal, &mut out[6..]);
        }
    }
}
