//! The hand in rapier: one dynamic body per [`HandModel`] link (mass, centre of mass and
//! inertia from the model, collision primitives as colliders), one motorised joint per model
//! joint, and a kinematic anchor that carries the root pose target.
//!
//! Joint values are read back from the bodies' relative poses, the same way for impulse
//! joints and for the multibody, so both models are measured with one ruler.

use crate::glam_bridge::{
    isometry_from_pose, isometry_to_pose, matrix_to_glam, point_to_glam, vector_from_glam,
};
use crate::hand::{HandModel, JointKind, Kinematics, Primitive};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3, convert};
use rapier3d::prelude::{
    ColliderBuilder, GenericJoint, GenericJointBuilder, ImpulseJointHandle, JointAxesMask, JointAxis,
    MassProperties, MotorModel, MultibodyJointHandle, MultibodyLinkId, PhysicsWorld, RigidBodyBuilder,
    RigidBodyHandle, RigidBodySet, RigidBodyVelocity, SharedShape, Vector,
};

use super::contacts;
use super::error::SimError;
use super::forces::impulse_to_force;
use super::hull::Hull;
use super::params::{JointModel, RootDrive, SimParams};

/// Links without inertia in the URDF (pure joint frames) get this much, so no dynamic body is
/// massless: small against the lightest ShadowHand link (2 g).
const MIN_LINK_MASS: f32 = 1e-4;
/// Principal inertia floor for the same reason (kg·m²).
const MIN_LINK_INERTIA: f32 = 1e-9;

/// A model joint as simulated.
#[derive(Clone, Debug)]
struct SimJoint {
    handle: JointHandle,
    /// The moved link and its parent (indices into the model's links).
    link: usize,
    parent: usize,
    /// The link's frame in its parent's at joint zero.
    origin: Isometry3<f32>,
    /// Unit axis in the link's frame.
    axis: Unit<Vector3<f32>>,
    /// The free axis of the rapier joint frame: `AngX` (revolute, continuous) or `LinX`.
    dof: JointAxis,
    lower: f32,
    upper: f32,
}

#[derive(Clone, Copy, Debug)]
enum JointHandle {
    Impulse(ImpulseJointHandle),
    Multibody(MultibodyJointHandle),
}

/// Joint error: how far the joints have come apart (zero for a multibody) and past their
/// limits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointViolation {
    /// Largest distance between a joint's two anchor points (m).
    pub linear: f32,
    /// Largest rotation about axes other than a joint's own (rad).
    pub angular: f32,
    /// Largest excursion of a joint's value past its range (rad or m; 0 within range).
    pub limit_excess: f32,
}

/// The hand's bodies and joints in one world.
#[derive(Clone, Debug)]
pub(crate) struct Hand {
    /// One body per model link, model order.
    links: Vec<RigidBodyHandle>,
    joints: Vec<SimJoint>,
    /// Kinematic body carrying the root target.
    anchor: RigidBodyHandle,
    kinematics: Kinematics<f32>,
    /// Forward-kinematics scratch, one pose per link.
    poses: Vec<Isometry3<f32>>,
    /// The motor target each joint has now, to touch rapier's joints only when one changes
    /// (a mutable joint access invalidates rapier's cached constraint layout).
    targets: Vec<f32>,
    /// Whether each joint's limit row is on (see [`Hand::set_targets`]).
    limited: Vec<bool>,
    limit_margin: f32,
}

impl Hand {
    /// Adds the hand at the identity root pose with all joints at zero (clamped to range).
    pub(crate) fn build(
        world: &mut PhysicsWorld,
        model: &HandModel,
        params: &SimParams,
    ) -> Result<Self, SimError> {
        let invalid = |reason: String| SimError::InvalidHand { reason };
        if model.links.first().is_none_or(|l| l.parent.is_some()) {
            return Err(invalid("the first link must be the root".into()));
        }
        let kinematics = Kinematics::<f32>::new(model);
        let mut poses = vec![Isometry3::identity(); model.links.len()];
        let zero: Vec<f32> = model.joints.iter().map(|j| j.clamp(0.0) as f32).collect();
        kinematics.forward(&Isometry3::identity(), &zero, &mut poses).map_err(|e| invalid(e.to_string()))?;

        let groups = contacts::hand_links(model);
        let mut links = Vec::with_capacity(model.links.len());
        for (l, link) in model.links.iter().enumerate() {
            let mass = (link.mass as f32).max(MIN_LINK_MASS);
            let mut inertia: Matrix3<f32> = convert(link.inertia);
            for i in 0..3 {
                inertia[(i, i)] = inertia[(i, i)].max(MIN_LINK_INERTIA);
            }
            // Armature (the actuator's reflected rotor inertia), added about every axis: about
            // the joint axis alone the anisotropic tensor makes the solver less stable.
            if link.joint.is_some() {
                inertia += Matrix3::identity() * params.finger_armature;
            }
            let com: Point3<f32> = convert(link.center_of_mass);
            let body = RigidBodyBuilder::dynamic()
                .pose(isometry_to_pose(&poses[l]))
                .additional_mass_properties(MassProperties::with_inertia_matrix(
                    point_to_glam(&com),
                    mass,
                    matrix_to_glam(&inertia),
                ))
                .gravity_scale(params.hand_gravity_scale)
                .can_sleep(false);
            let handle = world.bodies.insert(body);
            for primitive in &link.collision {
                let collider = collider(primitive)
                    .ok_or_else(|| invalid(format!("link {:?}: degenerate convex hull", link.name)))?
                    // Mass comes from the model's inertials, not from the shapes.
                    .density(0.0)
                    .friction(params.hand_friction)
                    .collision_groups(groups[l]);
                world.colliders.insert_with_parent(collider, handle, &mut world.bodies);
            }
            links.push(handle);
        }

        let mut joints = Vec::with_capacity(model.joints.len());
        for (j, joint) in model.joints.iter().enumerate() {
            let link = joint.link;
            let parent = model.links[link]
                .parent
                .ok_or_else(|| invalid(format!("joint {:?} moves the root", joint.name)))?;
            let origin: Isometry3<f32> = convert(model.links[link].origin);
            let axis: Unit<Vector3<f32>> = Unit::new_normalize(convert(joint.axis.into_inner()));
            let (locked, dof) = match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {
                    (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX)
                }
                JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
            };
            // Joint frames whose x is the joint axis, coinciding at joint zero.
            let frame2 = Isometry3::from_parts(Translation3::identity(), axis_frame(&axis));
            let frame1 = origin * frame2;
            let mut builder = GenericJointBuilder::new(locked)
                .local_frame1(isometry_to_pose(&frame1))
                .local_frame2(isometry_to_pose(&frame2))
                .contacts_enabled(false)
                .motor_model(dof, MotorModel::ForceBased)
                .motor_position(dof, zero[j], params.finger_stiffness, joint.damping as f32)
                .motor_max_force(dof, joint.effort as f32 * params.finger_effort_scale);
            if joint.kind != JointKind::Continuous {
                builder = builder.limits(dof, [joint.lower as f32, joint.upper as f32]);
            }
            let data: GenericJoint = builder.build();
            let (body1, body2) = (links[parent], links[link]);
            let reduced = match params.joint_model {
                JointModel::Impulse => false,
                JointModel::Multibody => true,
                JointModel::FingerMultibodies => parent != 0,
            };
            let handle = if reduced {
                JointHandle::Multibody(
                    world
                        .multibody_joints
                        .insert(body1, body2, data, true)
                        .ok_or_else(|| invalid(format!("joint {:?} closes a loop", joint.name)))?,
                )
            } else {
                JointHandle::Impulse(world.impulse_joints.insert(body1, body2, data, true))
            };
            joints.push(SimJoint {
                handle,
                link,
                parent,
                origin,
                axis,
                dof,
                lower: joint.lower as f32,
                upper: joint.upper as f32,
            });
        }

        let anchor = world.bodies.insert(RigidBodyBuilder::kinematic_position_based());
        let root = root_joint(params).contacts_enabled(false).build();
        world.impulse_joints.insert(anchor, links[0], root, true);

        let limited = joints.iter().map(|j| j.lower.is_finite()).collect();
        Ok(Self {
            links,
            joints,
            anchor,
            kinematics,
            poses,
            targets: zero,
            limited,
            limit_margin: params.limit_margin,
        })
    }

    /// Number of joints.
    pub(crate) fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Joint `j`'s range (`lower`, `upper`; infinite for a continuous joint).
    pub(crate) fn range(&self, j: usize) -> (f32, f32) {
        (self.joints[j].lower, self.joints[j].upper)
    }

    /// The palm's body.
    pub(crate) fn palm(&self) -> RigidBodyHandle {
        self.links[0]
    }

    /// The body of every link, model order.
    pub(crate) fn link_bodies(&self) -> &[RigidBodyHandle] {
        &self.links
    }

    /// Teleports the hand: root (palm) pose, joint values (in range), all velocities zero, the
    /// anchor on the root, motor targets = the joint values.
    pub(crate) fn place(&mut self, world: &mut PhysicsWorld, root: &Isometry3<f32>, joints: &[f32]) {
        self.kinematics
            .forward(root, joints, &mut self.poses)
            .expect("the caller checked the joint count against this hand");
        for (body, pose) in self.links.iter().zip(&self.poses) {
            if let Some(rb) = world.bodies.get_mut(*body) {
                rb.set_position(isometry_to_pose(pose), true);
                rb.set_vels(RigidBodyVelocity::zero(), true);
            }
        }
        if let Some(rb) = world.bodies.get_mut(self.anchor) {
            rb.set_position(isometry_to_pose(root), true);
            rb.set_next_kinematic_position(isometry_to_pose(root));
        }
        self.place_multibodies(world, joints);
        self.set_targets(world, joints, joints);
    }

    /// A multibody keeps its own generalized coordinates: move each multibody's to `joints`
    /// and rebuild its link poses from them (its root pose is read from the body set above).
    fn place_multibodies(&self, world: &mut PhysicsWorld, joints: &[f32]) {
        let coords: Vec<(MultibodyLinkId, usize, f32)> = self
            .joints
            .iter()
            .zip(joints)
            .filter(|(joint, _)| matches!(joint.handle, JointHandle::Multibody(_)))
            .filter_map(|(joint, &q)| {
                let link = world.multibody_joints.rigid_body_link(self.links[joint.link])?;
                Some((*link, joint.dof as usize, q))
            })
            .collect();
        let mut placed = Vec::new();
        for (link, _, _) in &coords {
            if placed.contains(&link.multibody) {
                continue;
            }
            placed.push(link.multibody);
            let Some(mb) = world.multibody_joints.get_multibody_mut(link.multibody) else {
                continue;
            };
            let mut disp = vec![0.0; mb.ndofs()];
            for (other, axis, q) in coords.iter().filter(|c| c.0.multibody == link.multibody) {
                if let Some(l) = mb.link(other.id) {
                    disp[l.assembly_id()] = q - l.joint().coords()[*axis];
                }
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&world.bodies, true);
            mb.generalized_velocity_mut().fill(0.0);
            mb.update_rigid_bodies(&mut world.bodies, true);
        }
    }

    /// Sets the motor targets of all joints (already in range) and switches each joint's limit
    /// row on only while its value or target is within `limit_margin` of a limit: a limit row
    /// costs as much as a locked one, and most of the time none is needed. Touches only the
    /// joints that change.
    pub(crate) fn set_targets(&mut self, world: &mut PhysicsWorld, targets: &[f32], values: &[f32]) {
        for (j, joint) in self.joints.iter().enumerate() {
            let (target, value) = (targets[j], values[j]);
            let near = |x: f32| x - joint.lower < self.limit_margin || joint.upper - x < self.limit_margin;
            let limited = joint.lower.is_finite() && (near(target) || near(value));
            if target.to_bits() == self.targets[j].to_bits() && limited == self.limited[j] {
                continue;
            }
            (self.targets[j], self.limited[j]) = (target, limited);
            let data = match joint.handle {
                JointHandle::Impulse(h) => world.impulse_joints.get_mut(h, false).map(|j| &mut j.data),
                JointHandle::Multibody(h) => world
                    .multibody_joints
                    .get_mut(h)
                    .and_then(|(mb, id)| mb.link_mut(id))
                    .map(|l| &mut l.joint.data),
            };
            if let Some(data) = data {
                data.motors[joint.dof as usize].target_pos = target;
                data.limit_axes.set(joint.dof.into(), limited);
            }
        }
    }

    /// The motor targets now in force (one per joint).
    pub(crate) fn targets(&self) -> &[f32] {
        &self.targets
    }

    /// Moves the anchor (the root target) to `pose` by the end of the next physics step.
    pub(crate) fn move_anchor(&self, world: &mut PhysicsWorld, pose: &Isometry3<f32>) {
        if let Some(rb) = world.bodies.get_mut(self.anchor) {
            rb.set_next_kinematic_position(isometry_to_pose(pose));
        }
    }

    /// Joint values and velocities read from the bodies' relative motion.
    pub(crate) fn read_joints(&self, bodies: &RigidBodySet, q: &mut [f32], qd: &mut [f32]) {
        for (j, joint) in self.joints.iter().enumerate() {
            let (parent, child) = (&bodies[self.links[joint.parent]], &bodies[self.links[joint.link]]);
            let frame = isometry_from_pose(parent.position()) * joint.origin;
            let pose = isometry_from_pose(child.position());
            let world_axis = pose.rotation * joint.axis.into_inner();
            (q[j], qd[j]) = match joint.dof {
                JointAxis::LinX => {
                    let offset = pose.translation.vector - frame.translation.vector;
                    let at = child.translation();
                    let rate = vector_from_glam(child.velocity_at_point(at) - parent.velocity_at_point(at));
                    (offset.dot(&world_axis), rate.dot(&world_axis))
                }
                _ => {
                    let angle = twist_angle(&(frame.rotation.inverse() * pose.rotation), &joint.axis);
                    let rate = vector_from_glam(child.angvel()) - vector_from_glam(parent.angvel());
                    (angle, rate.dot(&world_axis))
                }
            };
        }
    }

    /// Force (N) and torque (N·m) the root drive applied to the palm in the last physics
    /// step, world frame.
    pub(crate) fn root_effort(&self, world: &PhysicsWorld) -> (Vector3<f32>, Vector3<f32>) {
        let Some((_, joint)) = world.impulse_joints.joints_between(self.anchor, self.links[0]).next() else {
            return (Vector3::zeros(), Vector3::zeros());
        };
        // Locked rows (weld) keep their impulses in `impulses`, motor rows in the motors; both
        // in the joint frame, which is the anchor's, as applied to the anchor.
        let i: [f32; 6] = std::array::from_fn(|k| joint.impulses[k] + joint.data.motors[k].impulse);
        let frame = isometry_from_pose(world.bodies[self.anchor].position()).rotation;
        let to_force = -impulse_to_force(world);
        (frame * Vector3::new(i[0], i[1], i[2]) * to_force, frame * Vector3::new(i[3], i[4], i[5]) * to_force)
    }

    /// Torque (N·m) or force (N) that joint `j`'s motor and limit applied to the moved link in
    /// the last physics step, about (along) the joint axis.
    pub(crate) fn joint_effort(&self, world: &PhysicsWorld, j: usize) -> f32 {
        let joint = &self.joints[j];
        let data = match joint.handle {
            JointHandle::Impulse(h) => world.impulse_joints.get(h).map(|j| &j.data),
            JointHandle::Multibody(h) => {
                world.multibody_joints.get(h).and_then(|(mb, id)| mb.link(id)).map(|l| &l.joint.data)
            }
        };
        let axis = joint.dof as usize;
        data.map_or(0.0, |d| -(d.motors[axis].impulse + d.limits[axis].impulse) * impulse_to_force(world))
    }

    /// How far the joints have come apart (what a reduced-coordinate model never does).
    pub(crate) fn violation(&self, bodies: &RigidBodySet) -> JointViolation {
        let mut out = JointViolation::default();
        for joint in &self.joints {
            let frame = isometry_from_pose(bodies[self.links[joint.parent]].position()) * joint.origin;
            let pose = isometry_from_pose(bodies[self.links[joint.link]].position());
            let rel = frame.inverse() * pose;
            let (linear, rotation) = match joint.dof {
                // A slider may translate along its axis but not rotate.
                JointAxis::LinX => {
                    let t = rel.translation.vector;
                    ((t - joint.axis.into_inner() * t.dot(&joint.axis)).norm(), rel.rotation)
                }
                // A hinge may rotate about its axis but not translate.
                _ => {
                    let r = rel.rotation;
                    let twist = UnitQuaternion::from_axis_angle(&joint.axis, twist_angle(&r, &joint.axis));
                    (rel.translation.vector.norm(), twist.inverse() * r)
                }
            };
            out.linear = out.linear.max(linear);
            out.angular = out.angular.max(rotation.angle());
        }
        out
    }
}

/// The angle (rad, in [−π, π]) of `q`'s twist about `axis`. The quaternion's sign is fixed
/// first (w ≥ 0), so either of its two encodings gives the same angle.
fn twist_angle(q: &UnitQuaternion<f32>, axis: &Unit<Vector3<f32>>) -> f32 {
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    2.0 * (s * q.imag().dot(axis)).atan2(s * q.w)
}

/// The joint between the anchor and the palm.
fn root_joint(params: &SimParams) -> GenericJointBuilder {
    if params.root_drive == RootDrive::Weld {
        return GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES);
    }
    let mut b = GenericJointBuilder::new(JointAxesMask::empty());
    for axis in [JointAxis::LinX, JointAxis::LinY, JointAxis::LinZ] {
        b = b
            .motor_model(axis, MotorModel::ForceBased)
            .motor_position(axis, 0.0, params.root_stiffness, params.root_damping)
            .motor_max_force(axis, params.root_force_limit);
    }
    for axis in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ] {
        b = b
            .motor_model(axis, MotorModel::ForceBased)
            .motor_position(axis, 0.0, params.root_angular_stiffness, params.root_angular_damping)
            .motor_max_force(axis, params.root_torque_limit);
    }
    b
}

/// The rotation taking x to `axis` (minimal arc), as rapier completes joint frames.
fn axis_frame(axis: &Unit<Vector3<f32>>) -> UnitQuaternion<f32> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis)
        // x → −x: any half turn about an axis orthogonal to x.
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::PI))
}

/// A rapier collider for one model primitive (link frame); `None` for a degenerate hull.
fn collider(primitive: &Primitive) -> Option<ColliderBuilder> {
    let pose = |iso: &Isometry3<f64>| isometry_to_pose(&convert(*iso));
    let point = |p: &Point3<f64>| point_to_glam(&convert(*p));
    Some(match primitive {
        Primitive::Sphere { center, radius } => {
            ColliderBuilder::ball(*radius as f32).translation(point(center))
        }
        Primitive::Capsule { a, b, radius } => {
            ColliderBuilder::capsule_from_endpoints(point(a), point(b), *radius as f32)
        }
        Primitive::Cuboid { pose: p, half_extents } => {
            let h: Vector3<f32> = convert(*half_extents);
            ColliderBuilder::cuboid(h.x, h.y, h.z).position(pose(p))
        }
        Primitive::Cylinder { pose: p, radius, half_length } => {
            // rapier's cylinders run along y, the model's along z: a quarter turn about x.
            let along_z = p * nalgebra::UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                std::f64::consts::FRAC_PI_2,
            );
            ColliderBuilder::new(SharedShape::cylinder(*half_length as f32, *radius as f32))
                .position(pose(&along_z))
        }
        Primitive::ConvexHull { points } => {
            let points: Vec<Vector> = points.iter().map(point).collect();
            Hull::collider(&points)?
        }
    })
}
