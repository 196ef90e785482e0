//! [`Tabletop`]: one rapier world — table, object, hand — and the control step on it.

use crate::glam_bridge::{isometry_from_pose, isometry_to_pose, vector_from_glam};
use crate::hand::HandModel;
use crate::objects::Mesh;
use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::{
    FrictionModel, IntegrationParameters, PhysicsWorld, RigidBodyHandle, RigidBodyVelocity,
    SpringCoefficients, Vector,
};

use super::drive::{Drive, RejectedInputs};
use super::error::SimError;
use super::forces;
use super::hand::{Hand, JointViolation};
use super::params::SimParams;
use super::scene;
use super::state::SimState;

/// One tabletop world: the table top at z = 0 (unless [`SimParams::table`] is off), one object
/// (its convex pieces as one rigid body), the hand with its 6-DoF root.
///
/// Same calls on two worlds built alike give bit-identical states. A world's future depends
/// on its whole history (rapier keeps contact and solver caches), so for a trajectory that
/// depends only on [`Tabletop::place`]'s arguments, build a fresh world per episode.
///
/// ```
/// use nalgebra::{Isometry3, Point3, Vector3};
/// use unidex_common::sim::{SimParams, SimState, Tabletop};
/// use unidex_common::hand::HandModel;
/// use unidex_common::objects::Mesh;
///
/// let corners: Vec<_> = (0..8)
///     .map(|i| Point3::new(if i & 1 == 0 { -0.03 } else { 0.03 }, if i & 2 == 0 { -0.03 } else { 0.03 }, if i & 4 == 0 { -0.04 } else { 0.04 }))
///     .collect();
/// let cube = Mesh::hull_of(&corners)?;
/// let hand = HandModel::shadow_hand();
/// let mut world = Tabletop::new(&hand, &[cube], &SimParams::default())?;
/// let above = Isometry3::translation(0.0, 0.0, 0.3);
/// world.place(&Isometry3::translation(0.0, 0.0, 0.05), &above, &vec![0.0; hand.dof()])?;
/// world.settle(240)?;
/// world.step(&[0.0; 6], &[0.0; 18])?;
/// let mut state = SimState::default();
/// world.state(&mut state);
/// assert!((state.object.translation.z - 0.04).abs() < 0.002);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Tabletop {
    world: PhysicsWorld,
    hand: Hand,
    drive: Drive,
    object: RigidBodyHandle,
    params: SimParams,
    /// The state after the last good step: what [`Tabletop::state`] copies out and what a
    /// rollback restores.
    current: SimState,
    /// Where the next state is read before it is known to be finite.
    next: SimState,
    /// The message of the engine panic that ended this world, if one did.
    panicked: Option<String>,
}

impl Tabletop {
    /// Builds the world: the hand at the identity root pose with its joints at zero (clamped
    /// to range), the object at the origin. Call [`Tabletop::place`] next.
    pub fn new(hand: &HandModel, object_pieces: &[Mesh], params: &SimParams) -> Result<Self, SimError> {
        params.validate()?;
        let mut world = PhysicsWorld::new();
        let gravity = params.gravity_vector();
        world.gravity = Vector::new(gravity.x, gravity.y, gravity.z);
        world.integration_parameters = IntegrationParameters {
            dt: params.dt(),
            num_solver_iterations: params.solver_iterations as usize,
            num_internal_pgs_iterations: params.pgs_iterations as usize,
            num_internal_stabilization_iterations: params.stabilization_iterations as usize,
            warmstart_joints: params.warmstart_joints,
            joint_tree_solver: params.joint_tree_solver,
            // One friction row per contact point: the simplified model (one per manifold) was
            // found too weak to hold a grasp (issue 3).
            friction_model: FrictionModel::Coulomb,
            normalized_prediction_distance: params.contact_prediction,
            contact_recycling: params.contact_recycling,
            contact_softness: SpringCoefficients::new(params.contact_frequency, params.contact_damping_ratio),
            ..IntegrationParameters::default()
        };
        if params.table {
            scene::add_table(&mut world.bodies, &mut world.colliders, params);
        }
        let object = scene::add_object(&mut world.bodies, &mut world.colliders, object_pieces, params)?;
        let sim_hand = Hand::build(&mut world, hand, params)?;
        let drive = Drive::new(hand, sim_hand.targets());
        let dof = sim_hand.dof();
        let current = SimState { joints: vec![0.0; dof], joint_vel: vec![0.0; dof], ..SimState::default() };
        let next = current.clone();
        let mut out = Self {
            world,
            hand: sim_hand,
            drive,
            object,
            params: params.clone(),
            current,
            next,
            panicked: None,
        };
        out.refresh_state();
        Ok(out)
    }

    /// The parameters the world was built with.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Number of hand joints (22 for the ShadowHand).
    pub fn dof(&self) -> usize {
        self.hand.dof()
    }

    /// Number of finger targets [`Tabletop::step`] takes (18 for the ShadowHand).
    pub fn finger_count(&self) -> usize {
        self.drive.finger_count()
    }

    /// Teleports: object pose, hand root pose, one value per joint (clamped to range and
    /// counted if outside); all velocities zero; the root target is `root` and the joint
    /// targets are `joints`. Non-finite or wrongly sized arguments are refused and change
    /// nothing.
    pub fn place(
        &mut self,
        object: &Isometry3<f32>,
        root: &Isometry3<f32>,
        joints: &[f32],
    ) -> Result<(), SimError> {
        if joints.len() != self.dof() {
            return Err(SimError::Shape { what: "joint values", expected: self.dof(), got: joints.len() });
        }
        let finite_pose = |i: &Isometry3<f32>| {
            i.translation.vector.iter().chain(i.rotation.coords.iter()).all(|v| v.is_finite())
        };
        for (what, ok) in [
            ("object pose", finite_pose(object)),
            ("root pose", finite_pose(root)),
            ("joint values", joints.iter().all(|v| v.is_finite())),
        ] {
            if !ok {
                return Err(SimError::NonFinitePlacement { what });
            }
        }
        let joints: Vec<f32> = joints
            .iter()
            .enumerate()
            .map(|(j, &q)| {
                let (lo, hi) = self.hand.range(j);
                self.drive.admit_placed(q, lo, hi)
            })
            .collect();
        self.teleport(object, root, &joints);
        Ok(())
    }

    /// [`Tabletop::place`] with arguments known to be valid.
    fn teleport(&mut self, object: &Isometry3<f32>, root: &Isometry3<f32>, joints: &[f32]) {
        self.hand.place(&mut self.world, root, joints);
        if let Some(rb) = self.world.bodies.get_mut(self.object) {
            rb.set_position(isometry_to_pose(object), true);
            rb.set_vels(RigidBodyVelocity::zero(), true);
        }
        self.drive.reset(root, joints);
        self.refresh_state();
    }

    /// Lets the object fall and come to rest with the hand held at its targets: physics steps
    /// until the object's speeds stay under the `settle_*` thresholds of [`SimParams`] for
    /// `settle_rest_steps` steps, at most `max_steps`. Returns the physics steps taken.
    pub fn settle(&mut self, max_steps: usize) -> Result<usize, SimError> {
        let root = *self.drive.root();
        let mut still = 0;
        for step in 1..=max_steps {
            self.physics_step(&root)?;
            let rb = &self.world.bodies[self.object];
            if rb.linvel().length() < self.params.settle_linear_speed
                && rb.angvel().length() < self.params.settle_angular_speed
            {
                still += 1;
                if still >= self.params.settle_rest_steps {
                    return self.checked_refresh().map(|()| step);
                }
            } else {
                still = 0;
            }
        }
        self.checked_refresh().map(|()| max_steps)
    }

    /// One control step: 1/`control_hz` s in `substeps` physics steps.
    ///
    /// `root`: six commands in [−1, 1], pose-delta targets (translation along, rotation about
    /// world x, y, z; scales `root_translation_step`, `root_rotation_step` of [`SimParams`]);
    /// the anchor moves there evenly over the substeps. `fingers`: the finger position
    /// targets (rad) in [`Actuation`](crate::hand::Actuation) order; coupled joints
    /// follow. Non-finite values are replaced and out-of-range ones clamped, and both counted
    /// ([`Tabletop::rejected_inputs`]). A wrong finger count is refused before anything
    /// moves; a world gone non-finite is rolled back to the state before the step and
    /// reported ([`SimError::NonFiniteState`]).
    pub fn step(&mut self, root: &[f32; 6], fingers: &[f32]) -> Result<(), SimError> {
        let targets = self.drive.command_fingers(fingers, &self.hand)?;
        self.hand.set_targets(&mut self.world, targets, &self.current.joints);
        let from = *self.drive.root();
        let to = self.drive.command_root(root, &self.params);
        let substeps = self.params.substeps;
        for k in 1..=substeps {
            let pose = if k == substeps { to } else { from.lerp_slerp(&to, k as f32 / substeps as f32) };
            self.physics_step(&pose)?;
        }
        self.checked_refresh()
    }

    /// One physics step with the anchor moving to `anchor`; a non-finite world is rolled back,
    /// and a panic inside rapier is caught and ends the world ([`SimError::EnginePanic`]).
    fn physics_step(&mut self, anchor: &Isometry3<f32>) -> Result<(), SimError> {
        if let Some(message) = &self.panicked {
            return Err(SimError::EnginePanic { message: message.clone() });
        }
        self.hand.move_anchor(&mut self.world, anchor);
        let world = &mut self.world;
        if let Err(payload) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| world.step())) {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".to_owned());
            self.panicked = Some(message.clone());
            return Err(SimError::EnginePanic { message });
        }
        let quarantined = self.world.physics_pipeline.quarantine().bodies().len();
        if quarantined > 0 {
            return Err(self.roll_back(quarantined));
        }
        Ok(())
    }

    /// Restores the last good state (re-enabling what rapier's quarantine disabled), zeroes
    /// velocities, and returns the error that reports it.
    fn roll_back(&mut self, bodies: usize) -> SimError {
        for &h in self.hand.link_bodies().iter().chain([&self.object]) {
            if let Some(rb) = self.world.bodies.get_mut(h) {
                rb.set_enabled(true);
            }
        }
        let good = self.current.clone();
        let joints: Vec<f32> = good
            .joints
            .iter()
            .enumerate()
            .map(|(j, &q)| {
                let (lo, hi) = self.hand.range(j);
                q.clamp(lo, hi)
            })
            .collect();
        self.teleport(&good.object, &good.root, &joints);
        SimError::NonFiniteState { bodies }
    }

    /// [`Tabletop::refresh_state`], rolling the world back if what it read is not finite.
    fn checked_refresh(&mut self) -> Result<(), SimError> {
        if self.refresh_state() { Ok(()) } else { Err(self.roll_back(0)) }
    }

    /// Reads the world into `self.current` if every number is finite; returns whether it was
    /// (if not, `self.current` keeps the last good state).
    fn refresh_state(&mut self) -> bool {
        let bodies = &self.world.bodies;
        let palm = &bodies[self.hand.palm()];
        let object = &bodies[self.object];
        let s = &mut self.next;
        s.root = isometry_from_pose(palm.position());
        s.root_linvel = vector_from_glam(palm.linvel());
        s.root_angvel = vector_from_glam(palm.angvel());
        s.object = isometry_from_pose(object.position());
        s.object_linvel = vector_from_glam(object.linvel());
        s.object_angvel = vector_from_glam(object.angvel());
        self.hand.read_joints(bodies, &mut s.joints, &mut s.joint_vel);
        let finite = s.is_finite();
        if finite {
            std::mem::swap(&mut self.current, &mut self.next);
        }
        finite
    }

    /// Copies the state after the last step into `out` (no allocation once `out`'s vectors
    /// have the hand's length).
    pub fn state(&self, out: &mut SimState) {
        let s = &self.current;
        out.root = s.root;
        out.root_linvel = s.root_linvel;
        out.root_angvel = s.root_angvel;
        out.joints.clone_from(&s.joints);
        out.joint_vel.clone_from(&s.joint_vel);
        out.object = s.object;
        out.object_linvel = s.object_linvel;
        out.object_angvel = s.object_angvel;
    }

    /// Turns gravity to `gravity` (m/s², world frame) from the next step on, in place of
    /// [`SimParams::gravity_vector`]: grasp validation closes the hand without gravity, then
    /// turns it on.
    pub fn set_gravity(&mut self, gravity: &Vector3<f32>) {
        self.world.gravity = Vector::new(gravity.x, gravity.y, gravity.z);
    }

    /// Command values replaced or clamped since the world was built.
    pub fn rejected_inputs(&self) -> RejectedInputs {
        self.drive.rejected()
    }

    /// The root pose target in force (where the anchor is).
    pub fn root_target(&self) -> &Isometry3<f32> {
        self.drive.root()
    }

    /// The joint motor targets in force (rad or m, one per joint): the finger targets with
    /// the couplings applied.
    pub fn joint_targets(&self) -> &[f32] {
        self.hand.targets()
    }

    /// What the actuators applied in the last physics step (`6 + dof()` values; a shorter
    /// `out` gets the first ones): the root force (N) and torque (N·m) on the palm in the world
    /// frame, then each model joint's torque (N·m) or force (N), motor and limit together.
    pub fn joint_efforts(&self, out: &mut [f32]) {
        let (force, torque) = self.hand.root_effort(&self.world);
        let root = force.iter().chain(torque.iter()).copied();
        let joints = (0..self.dof()).map(|j| self.hand.joint_effort(&self.world, j));
        for (o, v) in out.iter_mut().zip(root.chain(joints)) {
            *o = v;
        }
    }

    /// Net contact force (N, world frame) on hand link `link` (index into the model's links)
    /// in the last physics step; zero for an unknown link.
    pub fn contact_force(&self, link: usize) -> Vector3<f32> {
        self.hand
            .link_bodies()
            .get(link)
            .map_or_else(Vector3::zeros, |&body| forces::contact_force(&self.world, body))
    }

    /// The hand links (indices into the model's links) that touch the object after the last
    /// physics step: a contact point within `within` of it (m; penetration counts).
    pub fn links_touching_object(&self, within: f32) -> Vec<usize> {
        let links = self.hand.link_bodies();
        let mut touching = vec![false; links.len()];
        forces::touching(&self.world, self.object, links, within, &mut touching);
        touching.iter().enumerate().filter(|(_, t)| **t).map(|(l, _)| l).collect()
    }

    /// How far the hand's joints have come apart, and past their limits, now (zero apart for
    /// a multibody).
    pub fn joint_violation(&self) -> JointViolation {
        let mut violation = self.hand.violation(&self.world.bodies);
        violation.limit_excess = (0..self.dof())
            .map(|j| {
                let (lower, upper) = self.hand.range(j);
                let q = self.current.joints[j];
                (lower - q).max(q - upper).max(0.0)
            })
            .fold(0.0, f32::max);
        violation
    }
}

#[cfg(test)]
mod tests {
    use crate::hand::HandModel;
    use crate::objects::Mesh;
    use nalgebra::{Isometry3, Point3};
    use rapier3d::prelude::{JointAxis, RigidBodyVelocity, Vector};

    use super::*;

    /// A 6 cm cube resting on the table, the open hand 30 cm up, one control step taken; and
    /// the state after it.
    fn cube_world(params: &SimParams) -> (Tabletop, SimState) {
        let corners: Vec<_> = (0..8)
            .map(|i| {
                Point3::new([-0.03, 0.03][i & 1], [-0.03, 0.03][(i >> 1) & 1], [-0.03, 0.03][(i >> 2) & 1])
            })
            .collect();
        let model = HandModel::shadow_hand();
        let mut world = Tabletop::new(&model, &[Mesh::hull_of(&corners).unwrap()], params).unwrap();
        world
            .place(
                &Isometry3::translation(0.0, 0.0, 0.03),
                &Isometry3::translation(0.0, 0.0, 0.3),
                &[0.0; 22],
            )
            .unwrap();
        world.step(&[0.0; 6], &[0.0; 18]).unwrap();
        let mut state = SimState::default();
        world.state(&mut state);
        (world, state)
    }

    #[test]
    fn a_world_gone_non_finite_is_rolled_back_and_reported() {
        let (mut world, before) = cube_world(&SimParams::default());
        // Corrupt the object the only way a world can go bad: from inside the solver.
        let nan = RigidBodyVelocity { linvel: Vector::splat(f32::NAN), angvel: Vector::ZERO };
        world.world.bodies[world.object].set_vels(nan, true);
        let err = world.step(&[0.0; 6], &[0.0; 18]).unwrap_err();
        assert!(matches!(err, SimError::NonFiniteState { .. }), "{err}");
        let mut after = SimState::default();
        world.state(&mut after);
        assert!(after.is_finite());
        assert_eq!(after.object.translation, before.object.translation);
        // The world keeps working.
        world.step(&[0.0; 6], &[0.0; 18]).unwrap();
        world.state(&mut after);
        assert!(after.is_finite());
    }

    #[test]
    fn a_panic_inside_rapier_ends_the_world_with_an_error_not_the_process() {
        let params = SimParams { joint_model: crate::sim::JointModel::Multibody, ..SimParams::default() };
        let (mut world, before) = cube_world(&params);
        // An inverted range on a multibody joint with a motor: rapier clamps the motor's
        // target velocity between the two and panics.
        let handle = world.world.multibody_joints.iter().map(|(h, ..)| h).next().unwrap();
        let (mb, id) = world.world.multibody_joints.get_mut(handle).unwrap();
        let joint = &mut mb.link_mut(id).unwrap().joint.data;
        joint.limits[JointAxis::AngX as usize].min = 1.0;
        joint.limits[JointAxis::AngX as usize].max = -1.0;
        joint.limit_axes.set(JointAxis::AngX.into(), true);
        let err = world.step(&[0.0; 6], &[0.0; 18]).unwrap_err();
        assert!(matches!(err, SimError::EnginePanic { .. }), "{err}");
        // The world refuses to step again and keeps the last good state to read.
        let again = world.step(&[0.0; 6], &[0.0; 18]).unwrap_err();
        assert!(matches!(again, SimError::EnginePanic { .. }), "{again}");
        let mut after = SimState::default();
        world.state(&mut after);
        assert_eq!(after.object.translation, before.object.translation);
    }
}
