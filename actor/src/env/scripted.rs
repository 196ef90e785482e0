//! A scripted grasp policy: descend onto the goal pose, close the fingers to the goal's joint
//! angles, lift the object to its target. It reads only the observation (canonical frame) and
//! the episode step, as a learned policy would; with the default goal (the top-down squeeze of
//! [`unidex_common::sim::TopDownGrasp`]) it is the proof that the physics can grasp.
//! [`ScriptedGrasp::replay`] executes a synthesised grasp the same way, with the care a grasp
//! at contact needs (`BENCHMARKS.md`, "Executing the dataset with a script that does not
//! strike its object").

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use unidex_common::env::ObsField;

use super::{EnvParams, FingerActions, HandSetup};

/// How far the script raises the hand per control step while lifting (m).
const LIFT_PER_STEP: f32 = 0.004;

/// [`ScriptedGrasp::replay`]'s share of the squeeze on the joints that drive a coupled one.
pub const REPLAY_DISTAL_SQUEEZE: f32 = 0.0;
/// [`ScriptedGrasp::replay`]'s stiffening of the finger targets.
pub const REPLAY_STIFFENING: f32 = 9.0;

/// Where a scripted episode moved its object, phase by phase: what `env rollout` reports to
/// say where grasps are lost.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct GraspTrace {
    /// How far the object moved during the approach (m, world).
    pub approach_shift: f32,
    /// How far the object moved during the close (m, world; the root holds still).
    pub close_shift: f32,
    /// How far the object slid in the palm's frame from the end of the close to the end of
    /// the episode, at its largest (m).
    pub lift_slip: f32,
    /// How far the object turned in the palm's frame over the same span, at its largest (rad).
    pub lift_turn: f32,
}

impl GraspTrace {
    /// Where a failed episode lost its object, given how far it may move in a phase
    /// (`tolerance`, m): `lift` if it slid in the hand while lifted (it fell, or hangs off its
    /// target), else the first of `approach` and `close` that pushed it away (lifted, but off
    /// its target), else `None` (held and in place, yet short of the target in time).
    pub fn lost_in(&self, tolerance: f32) -> Option<&'static str> {
        if self.lift_slip > tolerance {
            return Some("lift");
        }
        [("approach", self.approach_shift), ("close", self.close_shift)]
            .into_iter()
            .find(|&(_, shift)| shift > tolerance)
            .map(|(phase, _)| phase)
    }
}

/// Per env: the reference points a [`GraspTrace`] is measured from.
#[derive(Clone, Copy, Debug, Default)]
struct TraceState {
    trace: GraspTrace,
    /// The object's position at the episode's first step, then at the close's first step.
    object_at_phase: Vector3<f32>,
    /// The object's position and orientation in the root frame at the lift's first step.
    object_in_palm: (Vector3<f32>, UnitQuaternion<f32>),
}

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
    /// Whether the approach and close aim at the goal as it lay at the first step. Default
    /// false: the goal moves with the object. A hand that chases a goal on an object it has
    /// nudged pushes the object on along the table.
    pub fixed_goal: bool,
    /// Within this distance of the goal (m) ...
    pub slow_within: f32,
    /// ... the root moves at most this command (in [0, 1], of `root_translation_step` per
    /// step). Default 1: full speed to the end. At 0.6 m/s the palm strikes the object it
    /// arrives at.
    pub slow_command: f32,
    /// Steps over which the finger targets go from the open hand to the squeezed goal once
    /// closing starts. Default 0: at once. Fingers that arrive one after another push an
    /// object they do not yet hold.
    pub close_ramp_steps: u32,
    /// The share of the squeeze given to the flexion joints that drive a coupled joint (a
    /// finger's PIP, which its DIP follows). Default 1.
    pub distal_squeeze: f32,
    /// While closing and lifting, each finger target goes this many times its joint's error
    /// further (`t = s + k (s − q)`, `s` the squeezed goal, `q` the observed angle): stiffness
    /// a policy that reads the joint angles can add to the hand's kp. Default 0.
    pub stiffening: f32,
    translation_step: f32,
    rotation_step: f32,
    lift_height: f32,
    finger_actions: FingerActions,
    /// Per env: the object's height at the first step (its target is `lift_height` above).
    start_z: Vec<f32>,
    /// Per env: the goal root position and orientation in the world at the first step (kept
    /// with `fixed_goal` only).
    first_goal: Vec<(Vector3<f32>, UnitQuaternion<f32>)>,
    /// Joint angles of the open hand (all zero).
    open: Vec<f32>,
    /// The goal's joint angles with the squeeze (scratch).
    squeezed: Vec<f32>,
    /// Per env: the episode's trace so far.
    traces: Vec<TraceState>,
}

impl ScriptedGrasp {
    /// A script for `envs` environments of this hand with these parameters.
    pub fn new(hand: &HandSetup, params: &EnvParams, envs: usize) -> Self {
        Self {
            approach_steps: 40,
            close_steps: 50,
            lift_command: (LIFT_PER_STEP / params.sim.root_translation_step).min(1.0),
            squeeze: 0.0,
            fixed_goal: false,
            slow_within: 0.0,
            slow_command: 1.0,
            close_ramp_steps: 0,
            distal_squeeze: 1.0,
            stiffening: 0.0,
            translation_step: params.sim.root_translation_step,
            rotation_step: params.sim.root_rotation_step,
            lift_height: params.lift_height,
            finger_actions: params.finger_actions.clone(),
            start_z: vec![0.0; envs],
            first_goal: vec![(Vector3::zeros(), UnitQuaternion::identity()); envs],
            open: vec![0.0; hand.model.dof()],
            squeezed: vec![0.0; hand.model.dof()],
            traces: vec![TraceState::default(); envs],
        }
    }

    /// The trace of env `env`'s episode so far: taken when its episode ends.
    pub fn trace(&self, env: usize) -> GraspTrace {
        self.traces[env].trace
    }

    /// The script that executes a dataset grasp (one at contact, from `unidex synth`): the
    /// goal fixed where it lay, the last 3 cm at 0.1 of full speed, the fingers closed over 30
    /// steps and squeezed `squeeze` rad past the goal (`BENCHMARKS.md`, "Executing the
    /// dataset with a script that does not strike its object", measures each) on the
    /// knuckles and the thumb only, its targets stiffened ninefold. Squeezed at the PIP too,
    /// the fingers curl to their limits past the object; at kp 1 alone, the digits the squeeze
    /// does not drive give way under the object's weight (`BENCHMARKS.md`, "Where the replayed
    /// grasps are lost").
    pub fn replay(hand: &HandSetup, params: &EnvParams, envs: usize, squeeze: f32) -> Self {
        Self {
            squeeze,
            fixed_goal: true,
            slow_within: 0.03,
            slow_command: 0.1,
            close_ramp_steps: 30,
            distal_squeeze: REPLAY_DISTAL_SQUEEZE,
            stiffening: REPLAY_STIFFENING,
            ..Self::new(hand, params, envs)
        }
    }

    /// Updates env `env`'s trace with the observation of step `step`.
    fn follow(&mut self, env: usize, step: u32, object: Isometry3<f32>, root: Isometry3<f32>) {
        let state = &mut self.traces[env];
        let in_palm = root.inverse() * object;
        let in_palm = (in_palm.translation.vector, in_palm.rotation);
        let object = object.translation.vector;
        let (close, lift) = (self.approach_steps, self.approach_steps + self.close_steps);
        if step == 0 {
            *state = TraceState { object_at_phase: object, ..TraceState::default() };
        } else if step <= close {
            state.trace.approach_shift = (object - state.object_at_phase).norm();
        } else if step <= lift {
            state.trace.close_shift = (object - state.object_at_phase).norm();
        } else {
            let (position, rotation) = state.object_in_palm;
            state.trace.lift_slip = state.trace.lift_slip.max((in_palm.0 - position).norm());
            state.trace.lift_turn = state.trace.lift_turn.max(in_palm.1.angle_to(&rotation));
        }
        if step == close {
            state.object_at_phase = object;
        }
        if step == lift {
            state.object_in_palm = in_palm;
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
        let mut goal_pos = object_rot * vector(ObsField::GoalRootPos) + object_pos;
        let mut goal_rot = object_rot * rotation(ObsField::GoalRootRot);
        if self.fixed_goal {
            if step == 0 {
                self.first_goal[env] = (goal_pos, goal_rot);
            }
            (goal_pos, goal_rot) = self.first_goal[env];
        }
        let goal_joints = read(ObsField::GoalJoints);
        self.follow(
            env,
            step,
            Isometry3::from_parts(object_pos.into(), object_rot),
            Isometry3::from_parts(root_pos.into(), root_rot),
        );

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
            let mut dt = (goal_pos - root_pos) / self.translation_step;
            let limit =
                if dt.norm() * self.translation_step < self.slow_within { self.slow_command } else { 1.0 };
            if dt.norm() > limit {
                dt *= limit / dt.norm();
            }
            let dr = (goal_rot * root_rot.inverse()).scaled_axis() / self.rotation_step;
            for (o, v) in root.iter_mut().zip(dt.iter().chain(dr.iter())) {
                *o = v.clamp(-1.0, 1.0);
            }
        }
        out[..6].copy_from_slice(&root);
        // A mapping with a reach opens and closes the hand by itself as the root comes in.
        if closing || self.finger_actions.reaches() {
            // The fraction of the way from the open hand to the squeezed goal.
            let closed = match self.close_ramp_steps {
                0 => 1.0,
                n => ((step.saturating_sub(self.approach_steps) + 1) as f32 / n as f32).min(1.0),
            };
            for ((s, g), o) in self.squeezed.iter_mut().zip(goal_joints).zip(&self.open) {
                *s = o + closed * (g - o);
            }
            let angles = read(ObsField::JointPos);
            for (k, (&j, sign)) in hand.actuation.finger_joints().iter().zip(&hand.flexion).enumerate() {
                let share = if hand.actuation.actuators[6 + k].drives_also.is_empty() {
                    1.0
                } else {
                    self.distal_squeeze
                };
                let target = &mut self.squeezed[j];
                *target += share * closed * self.squeeze * sign;
                *target += self.stiffening * (*target - angles[j]);
            }
            self.finger_actions.hold(hand, &self.squeezed, &mut out[6..]);
        } else {
            let root_to_goal = (goal_pos - root_pos).norm();
            self.finger_actions.actions(hand, &self.open, goal_joints, root_to_goal, &mut out[6..]);
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use unidex_common::env::{ObsConfig, ObsField};

    use super::*;

    /// An observation with the object at `object`, the root at `root` (identity rotations),
    /// the goal root 5 cm along x from the object and every goal joint at `goal`.
    fn observation(hand: &HandSetup, object: Vector3<f32>, root: Vector3<f32>, goal: f32) -> Vec<f32> {
        let mut obs = vec![0.0; hand.layout.len()];
        let mut put = |field: ObsField, values: &[f32]| obs[hand.layout.range(field)].copy_from_slice(values);
        let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        put(ObsField::ObjectPos, object.as_slice());
        put(ObsField::ObjectRot, &[1.0, 0.0, 0.0, 0.0]);
        put(ObsField::RootPos, root.as_slice());
        put(ObsField::RootRot, &identity);
        put(ObsField::GoalRootPos, &[0.05, 0.0, 0.0]);
        put(ObsField::GoalRootRot, &identity);
        put(ObsField::GoalJoints, &vec![goal; hand.model.dof()]);
        obs
    }

    /// The replay's squeeze share of finger actuator `k`: none on the joints that drive a
    /// coupled one.
    fn replay_share(hand: &HandSetup, k: usize) -> f32 {
        if hand.actuation.actuators[6 + k].drives_also.is_empty() { 1.0 } else { 0.0 }
    }

    #[test]
    fn the_replay_script_keeps_its_first_goal_slows_near_it_and_closes_over_its_ramp() {
        let hand = HandSetup::shadow_hand(&ObsConfig::default()).unwrap();
        let params = EnvParams::default();
        let mut replay = ScriptedGrasp::replay(&hand, &params, 1, 0.5);
        // The ramp alone here; the stiffening has its own test.
        replay.stiffening = 0.0;
        let mut chase = ScriptedGrasp::new(&hand, &params, 1);
        let mut action = vec![0.0; hand.action_len()];
        let object = Vector3::new(0.0, 0.0, 0.03);
        let goal = object + Vector3::new(0.05, 0.0, 0.0);

        // Far out: full speed toward the goal.
        let obs = observation(&hand, object, goal + Vector3::new(0.1, 0.0, 0.0), 0.8);
        replay.act(0, 0, &obs, &hand, &mut action);
        assert!((action[0] + 1.0).abs() < 1e-6 && action[1].abs() < 1e-6, "{:?}", &action[..6]);
        chase.act(0, 0, &obs, &hand, &mut action);

        // 2 cm out, the object nudged 4 cm along y: the replay aims where the goal was, at a
        // tenth of full speed; the default script follows the object.
        let nudged = observation(
            &hand,
            object + Vector3::new(0.0, 0.04, 0.0),
            goal + Vector3::new(0.02, 0.0, 0.0),
            0.8,
        );
        replay.act(0, 1, &nudged, &hand, &mut action);
        let command = Vector3::new(action[0], action[1], action[2]);
        assert!(
            (command.norm() - 0.1).abs() < 1e-5 && command.x < 0.0 && action[1].abs() < 1e-6,
            "{command}"
        );
        chase.act(0, 1, &nudged, &hand, &mut action);
        assert!(action[1] > 0.5, "the default script chases the object: {:?}", &action[..6]);

        // Closing: a thirtieth of the way to the squeezed goal at the first closing step, all
        // of it from the thirtieth on.
        let at_goal = observation(&hand, object, goal, 0.8);
        let mut targets = vec![0.0; hand.actuation.finger_count()];
        for (k, fraction) in [(0, 1.0 / 30.0), (29, 1.0), (40, 1.0)] {
            replay.act(0, replay.approach_steps + k, &at_goal, &hand, &mut action);
            hand.finger_targets(&action[6..], &mut targets);
            for (i, (&t, &flex)) in targets.iter().zip(&hand.flexion).enumerate() {
                let (lo, hi) = hand.finger_ranges[i];
                let expected = (fraction * (0.8 + 0.5 * flex * replay_share(&hand, i))).clamp(lo, hi);
                assert!((t - expected).abs() < 1e-4, "step {k}, actuator {i}: {t} vs {expected}");
            }
            assert!(action[..6].iter().all(|&a| a == 0.0), "the root holds still while closing");
        }
    }

    #[test]
    fn the_replay_squeezes_knuckles_and_thumb_and_stiffens_targets_against_the_lag() {
        let hand = HandSetup::shadow_hand(&ObsConfig::default()).unwrap();
        let mut replay = ScriptedGrasp::replay(&hand, &EnvParams::default(), 1, 0.1);
        let step = replay.approach_steps + replay.close_ramp_steps;
        let object = Vector3::new(0.0, 0.0, 0.03);
        let mut obs = observation(&hand, object, object + Vector3::new(0.05, 0.0, 0.0), 0.2);
        // Every joint 0.02 rad short of its goal.
        obs[hand.layout.range(ObsField::JointPos)].fill(0.18);
        let mut action = vec![0.0; hand.action_len()];
        replay.act(0, step, &obs, &hand, &mut action);
        let mut targets = vec![0.0; hand.actuation.finger_count()];
        hand.finger_targets(&action[6..], &mut targets);
        for (k, (&t, &flex)) in targets.iter().zip(&hand.flexion).enumerate() {
            let squeezed = 0.2 + 0.1 * flex * replay_share(&hand, k);
            let (lo, hi) = hand.finger_ranges[k];
            let expected = (squeezed + REPLAY_STIFFENING * (squeezed - 0.18)).clamp(lo, hi);
            assert!((t - expected).abs() < 1e-4, "actuator {k}: {t} vs {expected}");
        }
        assert!(
            (0..targets.len()).any(|k| replay_share(&hand, k) == 0.0 && hand.flexion[k] != 0.0),
            "the hand has distal flexion joints the replay leaves unsqueezed"
        );
    }

    #[test]
    fn the_trace_puts_a_failure_down_to_the_phase_that_moved_the_object() {
        let hand = HandSetup::shadow_hand(&ObsConfig::default()).unwrap();
        let mut script = ScriptedGrasp::replay(&hand, &EnvParams::default(), 1, 0.0);
        let (close, lift) = (script.approach_steps, script.approach_steps + script.close_steps);
        let mut action = vec![0.0; hand.action_len()];
        let object = Vector3::new(0.0, 0.0, 0.03);
        let palm = Vector3::new(0.05, 0.0, 0.03);
        let lifted = Vector3::new(0.0, 0.0, 0.1);
        // Pushed 1 cm in the approach, 3 cm in the close, then left 7 cm behind by the lift.
        for (step, object, root) in [
            (0, object, palm + Vector3::new(0.1, 0.0, 0.0)),
            (close, object + Vector3::new(0.01, 0.0, 0.0), palm),
            (lift, object + Vector3::new(0.04, 0.0, 0.0), palm),
            (lift + 10, object + Vector3::new(0.04, 0.0, 0.03), palm + lifted),
            (lift + 20, object + Vector3::new(0.04, 0.0, 0.0), palm),
        ] {
            script.act(0, step, &observation(&hand, object, root, 0.5), &hand, &mut action);
        }
        let trace = script.trace(0);
        assert!((trace.approach_shift - 0.01).abs() < 1e-5, "{trace:?}");
        assert!((trace.close_shift - 0.03).abs() < 1e-5, "{trace:?}");
        assert!((trace.lift_slip - 0.07).abs() < 1e-5, "the largest slip is kept: {trace:?}");
        assert_eq!(trace.lost_in(0.02), Some("lift"));
        let held = GraspTrace { lift_slip: 0.0, ..trace };
        assert_eq!(held.lost_in(0.02), Some("close"), "held, but pushed off its target");
        assert_eq!(GraspTrace::default().lost_in(0.02), None);
        // A new episode starts a new trace.
        script.act(0, 0, &observation(&hand, object, palm, 0.5), &hand, &mut action);
        assert_eq!(script.trace(0), GraspTrace::default());
    }
}
