//! [`SimParams`]: every number of the tabletop physics, in one `Default + serde` value.

use serde::{Deserialize, Serialize};

use super::error::SimError;

/// How the hand's finger joints are simulated. Chosen by measurement (see `BENCHMARKS.md`,
/// "Environment physics"): all build the same bodies, colliders, limits and motors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointModel {
    /// One rigid body per link, joined by rapier impulse joints (maximal coordinates): the
    /// fast one, and the one that holds grasps; joints stretch by millimetres under a full
    /// squeeze. The default.
    #[default]
    Impulse,
    /// One rapier multibody for the whole hand (reduced coordinates): joints never stretch,
    /// but the dense 28-DoF mass matrix makes it 6–8× slower.
    Multibody,
    /// One multibody per finger (reduced coordinates inside the finger), each joined to the
    /// palm by an impulse joint: smaller mass matrices, still 3× slower than impulse joints.
    FingerMultibodies,
}

/// How the palm follows the root pose target. Either way the target is a kinematic anchor
/// body that [`Tabletop::step`](super::Tabletop::step) moves smoothly to the commanded pose.
/// Chosen by measurement (see `BENCHMARKS.md`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RootDrive {
    /// A rigid weld: the palm follows the anchor whatever it pushes against, like the stiff
    /// position-controlled root of the reference's simulator. The default: the squeeze holds
    /// every bundled box with it.
    #[default]
    Weld,
    /// Six force-limited PD axes (3 linear, 3 angular; the `root_*` stiffness, damping and
    /// limit fields) between anchor and palm: the table or a heavy object can stop the hand,
    /// but the compliant palm lets most squeezed boxes slip.
    Motors,
}

/// Parameters of one tabletop world. Lengths in metres, angles in radians, SI otherwise.
///
/// Root commands are **pose-delta targets**: command `c ∈ [−1, 1]⁶` moves the root target by
/// `c[0..3] · root_translation_step` metres along world x, y, z and rotates it by
/// `c[3..6] · root_rotation_step` radians about world x, y, z, once per control step. The
/// palm follows the target through [`RootDrive`]. The `root_stiffness` … `root_torque_limit`
/// fields apply to [`RootDrive::Motors`] only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Control steps per simulated second (Hz). Default 60.
    pub control_hz: f32,
    /// rapier steps (collision detection + solve) per control step. Default 1.
    ///
    /// rapier's solver substeps by itself: each of its `solver_iterations` integrates
    /// velocities and positions over `dt / solver_iterations`. The default integrates six
    /// times per control step (360 Hz, finer than the MuJoCo reference's 2 × 120 Hz) and
    /// detects contacts once, with speculative contacts 2 cm ahead. Measured against
    /// 2 steps × 4 iterations (`BENCHMARKS.md`, "Integration"): 1.4× the speed, the same box
    /// grasps at scale 0.08, fewer at 0.10.
    pub substeps: u32,
    /// rapier solver iterations (= integration substeps) per rapier step
    /// (`num_solver_iterations`). Default 6.
    pub solver_iterations: u32,
    /// Projected Gauss–Seidel sweeps per solver iteration (`num_internal_pgs_iterations`).
    /// Default 1.
    pub pgs_iterations: u32,
    /// Position-stabilisation sweeps per solver iteration
    /// (`num_internal_stabilization_iterations`): sweeps without the position-error bias, and
    /// the only ones that solve friction (rapier's default). Default 1.
    pub stabilization_iterations: u32,
    /// Start each step's joint impulses from the last step's (`warmstart_joints`).
    /// Default false.
    pub warmstart_joints: bool,
    /// Solve each tree of impulse joints (the hand) exactly after the contacts of every solver
    /// pass (`joint_tree_solver`, the patched rapier in `vendor/rapier3d`). Under a squeeze the
    /// finger joints then stay within 0.5 mm of their anchors and 0.012 rad of their limits
    /// (centimetres and radians without), at two thirds of the default speed (`BENCHMARKS.md`).
    /// A grasp then holds best with `pgs_iterations` 2 and `finger_armature` 1e-3: a contact on
    /// a finger sees only its link's mass, so it converges with the tree over the sweeps
    /// (`BENCHMARKS.md`, "Contacts and the tree: sweeps and armature"). Default false.
    pub joint_tree_solver: bool,
    /// Gravitational acceleration (m/s²), along `gravity_direction`. Default 9.81.
    pub gravity: f32,
    /// The direction gravity pulls in (world frame; normalised when the world is built, so
    /// any non-zero length will do). Default [0, 0, −1], down onto the table. Grasp
    /// validation turns it to each of the six axis directions.
    pub gravity_direction: [f32; 3],
    /// Whether the world has the table top (the half-space below z = 0). Default true. Grasp
    /// validation holds the object in the hand alone, with no table to rest it on.
    pub table: bool,
    /// Gravity on the hand as a fraction of `gravity`. Default 0: as in the reference's
    /// simulator setup the hand floats, the arm that would carry it is not simulated.
    pub hand_gravity_scale: f32,
    /// Object density (kg/m³). Default 500.
    pub object_density: f32,
    /// Friction coefficient of the object's colliders. Default 2.0, so that hand–object
    /// contacts combine (by the average) to μ = 1.5: at μ = 1 the scripted top-down grasp
    /// holds cylinders a tenth as often (`BENCHMARKS.md`).
    pub object_friction: f32,
    /// Friction coefficient of the hand's colliders (hand–hand contacts: μ = 1). Default 1.0.
    pub hand_friction: f32,
    /// Friction coefficient of the table top. Default 0.5. Pairs combine by the average.
    pub table_friction: f32,
    /// Natural frequency of the contacts' soft constraints (Hz). Default 30, rapier's.
    pub contact_frequency: f32,
    /// Damping ratio of the contacts' soft constraints. Default 10, rapier's.
    pub contact_damping_ratio: f32,
    /// Let rapier keep a contact pair's points while the pair moved less than its recycle
    /// distance (`contact_recycling`). Default true, rapier's.
    pub contact_recycling: bool,
    /// Distance below which rapier creates (speculative) contacts (m). Default 0.02, rapier's.
    pub contact_prediction: f32,
    /// Finger motor stiffness kp (N·m/rad); damping and force limits come from the hand model
    /// (URDF `damping` and `effort`). Default 1.0.
    pub finger_stiffness: f32,
    /// Each finger motor's force limit as a multiple of the hand model's `effort`. Default 1.
    /// Grasp validation raises it: a stiff position motor at its effort limit pushes with a
    /// constant force, and unbalanced constant forces shove a free object out of the hand
    /// (`BENCHMARKS.md`, "Grasp validation the reference's way").
    pub finger_effort_scale: f32,
    /// Armature: rotor inertia reflected to each finger joint (kg·m²), added to the principal
    /// moments of the link the joint moves. Default 3e-4. The reference's MuJoCo ShadowHand
    /// puts 0.001 on every joint; without any, the light links (2–16 g) lag far behind a
    /// moving palm in rapier's iterative solver, and above ~1e-3 the root motors oscillate
    /// (see `BENCHMARKS.md`).
    pub finger_armature: f32,
    /// A joint's limit row is solved only while its value or target is within this of the
    /// limit (rad or m); elsewhere the limit cannot be reached within a step. Default 0.2.
    pub limit_margin: f32,
    /// Finger joints as impulse joints or one multibody. Default [`JointModel::Impulse`].
    pub joint_model: JointModel,
    /// Weld or motors between root target and palm. Default [`RootDrive::Weld`].
    pub root_drive: RootDrive,
    /// Root target translation per control step at command 1 (m). Default 0.01 (0.6 m/s).
    pub root_translation_step: f32,
    /// Root target rotation per control step at command 1 (rad). Default 0.05 (3 rad/s).
    pub root_rotation_step: f32,
    /// Linear root motor stiffness (N/m). Default 2000.
    pub root_stiffness: f32,
    /// Linear root motor damping (N·s/m). Default 60 (about critical for the 0.6 kg hand).
    pub root_damping: f32,
    /// Largest force of each linear root motor (N). Default 30.
    pub root_force_limit: f32,
    /// Angular root motor stiffness (N·m/rad). Default 10.
    pub root_angular_stiffness: f32,
    /// Angular root motor damping (N·m·s/rad). Default 0.5.
    pub root_angular_damping: f32,
    /// Largest torque of each angular root motor (N·m). Default 5.
    pub root_torque_limit: f32,
    /// [`Tabletop::settle`](super::Tabletop::settle) stops once the object's speed stays below
    /// this (m/s) ... Default 0.005.
    pub settle_linear_speed: f32,
    /// ... and its angular speed below this (rad/s) ... Default 0.05.
    pub settle_angular_speed: f32,
    /// ... for this many consecutive physics steps. Default 10.
    pub settle_rest_steps: u32,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            control_hz: 60.0,
            substeps: 1,
            solver_iterations: 6,
            pgs_iterations: 1,
            stabilization_iterations: 1,
            warmstart_joints: false,
            joint_tree_solver: false,
            gravity: 9.81,
            gravity_direction: [0.0, 0.0, -1.0],
            table: true,
            hand_gravity_scale: 0.0,
            object_density: 500.0,
            object_friction: 2.0,
            hand_friction: 1.0,
            table_friction: 0.5,
            contact_frequency: 30.0,
            contact_damping_ratio: 10.0,
            contact_recycling: true,
            contact_prediction: 0.02,
            finger_stiffness: 1.0,
            finger_effort_scale: 1.0,
            finger_armature: 3e-4,
            limit_margin: 0.2,
            joint_model: JointModel::Impulse,
            root_drive: RootDrive::Weld,
            root_translation_step: 0.01,
            root_rotation_step: 0.05,
            root_stiffness: 2000.0,
            root_damping: 60.0,
            root_force_limit: 30.0,
            root_angular_stiffness: 10.0,
            root_angular_damping: 0.5,
            root_torque_limit: 5.0,
            settle_linear_speed: 0.005,
            settle_angular_speed: 0.05,
            settle_rest_steps: 10,
        }
    }
}

impl SimParams {
    /// Gravity as a world vector (m/s²): `gravity` along the normalised `gravity_direction`.
    #[must_use]
    pub fn gravity_vector(&self) -> nalgebra::Vector3<f32> {
        let [x, y, z] = self.gravity_direction;
        nalgebra::Vector3::new(x, y, z).normalize() * self.gravity
    }

    /// Length of one physics step (s).
    #[must_use]
    pub fn dt(&self) -> f32 {
        self.control_dt() / self.substeps as f32
    }

    /// Length of one control step (s).
    #[must_use]
    pub fn control_dt(&self) -> f32 {
        1.0 / self.control_hz
    }

    /// Refuses values no world can be built from, naming the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let positive = [
            ("control_hz", self.control_hz),
            ("object_density", self.object_density),
            ("contact_prediction", self.contact_prediction),
            ("contact_frequency", self.contact_frequency),
            ("contact_damping_ratio", self.contact_damping_ratio),
            ("finger_stiffness", self.finger_stiffness),
            ("finger_effort_scale", self.finger_effort_scale),
            ("root_stiffness", self.root_stiffness),
            ("root_force_limit", self.root_force_limit),
            ("root_angular_stiffness", self.root_angular_stiffness),
            ("root_torque_limit", self.root_torque_limit),
        ];
        let non_negative = [
            ("gravity", self.gravity),
            ("hand_gravity_scale", self.hand_gravity_scale),
            ("finger_armature", self.finger_armature),
            ("limit_margin", self.limit_margin),
            ("object_friction", self.object_friction),
            ("hand_friction", self.hand_friction),
            ("table_friction", self.table_friction),
            ("root_translation_step", self.root_translation_step),
            ("root_rotation_step", self.root_rotation_step),
            ("root_damping", self.root_damping),
            ("root_angular_damping", self.root_angular_damping),
            ("settle_linear_speed", self.settle_linear_speed),
            ("settle_angular_speed", self.settle_angular_speed),
        ];
        let bad = |name: &'static str, value: f32, rule: &'static str| SimError::InvalidParam {
            name,
            value: value.to_string(),
            rule,
        };
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(name, value, "a finite number > 0"));
            }
        }
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(name, value, "a finite number >= 0"));
            }
        }
        let direction = nalgebra::Vector3::from(self.gravity_direction);
        if !(direction.iter().all(|v| v.is_finite()) && direction.norm() > 1e-6) {
            return Err(SimError::InvalidParam {
                name: "gravity_direction",
                value: format!("{:?}", self.gravity_direction),
                rule: "a finite, non-zero vector",
            });
        }
        for (name, value) in [
            ("substeps", self.substeps),
            ("solver_iterations", self.solver_iterations),
            ("pgs_iterations", self.pgs_iterations),
        ] {
            if value == 0 {
                return Err(bad(name, value as f32, "at least 1"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_documented_ones() {
        let p = SimParams::default();
        assert_eq!((p.control_hz, p.substeps, p.solver_iterations), (60.0, 1, 6));
        assert_eq!((p.pgs_iterations, p.warmstart_joints), (1, false));
        assert_eq!((p.gravity, p.hand_gravity_scale, p.object_density), (9.81, 0.0, 500.0));
        assert_eq!((p.gravity_direction, p.table), ([0.0, 0.0, -1.0], true));
        assert_eq!(p.gravity_vector(), nalgebra::Vector3::new(0.0, 0.0, -9.81));
        assert_eq!((p.object_friction, p.hand_friction, p.table_friction), (2.0, 1.0, 0.5));
        assert_eq!((p.contact_prediction, p.contact_recycling), (0.02, true));
        assert_eq!(
            (p.contact_frequency, p.contact_damping_ratio, p.stabilization_iterations),
            (30.0, 10.0, 1)
        );
        assert_eq!((p.finger_stiffness, p.finger_armature, p.limit_margin), (1.0, 3e-4, 0.2));
        assert_eq!(p.finger_effort_scale, 1.0);
        assert_eq!((p.joint_model, p.root_drive), (JointModel::Impulse, RootDrive::Weld));
        assert_eq!((p.root_translation_step, p.root_rotation_step), (0.01, 0.05));
        assert_eq!((p.root_stiffness, p.root_damping, p.root_force_limit), (2000.0, 60.0, 30.0));
        assert_eq!((p.root_angular_stiffness, p.root_angular_damping, p.root_torque_limit), (10.0, 0.5, 5.0));
        assert_eq!((p.settle_linear_speed, p.settle_angular_speed, p.settle_rest_steps), (0.005, 0.05, 10));
        assert!((p.dt() - 1.0 / 60.0).abs() < 1e-9);
        p.validate().unwrap();
    }

    #[test]
    fn serde_round_trips_and_fills_defaults() {
        let p: SimParams = serde_json::from_str(r#"{"substeps": 4, "joint_model": "multibody"}"#).unwrap();
        assert_eq!(p.substeps, 4);
        assert_eq!(p.joint_model, JointModel::Multibody);
        assert_eq!(p.control_hz, 60.0);
        let back: SimParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
        assert!(serde_json::from_str::<SimParams>(r#"{"substep": 4}"#).is_err());
    }

    #[test]
    fn invalid_values_are_refused_by_name() {
        let p = SimParams { object_density: f32::NAN, ..SimParams::default() };
        assert!(p.validate().unwrap_err().to_string().contains("object_density"));
        let p = SimParams { substeps: 0, ..SimParams::default() };
        assert!(p.validate().unwrap_err().to_string().contains("substeps"));
        let p = SimParams { gravity_direction: [0.0; 3], ..SimParams::default() };
        assert!(p.validate().unwrap_err().to_string().contains("gravity_direction"));
    }
}
