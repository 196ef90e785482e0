//! The hand as plain data: links in topological order, the movable joints, collision primitives.
//!
//! Everything else in [`crate::hand`] — both forward-kinematics implementations, the SDF and
//! the actuation map — is computed from this one description, so the models cannot drift apart.

use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};
use serde::Serialize;

/// How a movable joint moves its child link.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about the axis (radians), with finite limits.
    Revolute,
    /// Rotation about the axis without limits.
    Continuous,
    /// Translation along the axis (metres).
    Prismatic,
}

/// `joint = multiplier · leader + offset`: a joint driven by another one (a tendon coupling).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Mimic {
    /// Index (into [`HandModel::joints`]) of the joint that is followed.
    pub leader: usize,
    /// Gain on the leader's value.
    pub multiplier: f64,
    /// Added after the gain (radians or metres).
    pub offset: f64,
}

/// A movable joint. Its motion is applied after its child link's fixed origin.
#[derive(Clone, Debug, Serialize)]
pub struct Joint {
    /// Name as in the URDF (`FFJ3`, ...).
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Index of the link this joint moves.
    pub link: usize,
    /// Unit axis in the child link's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit (radians or metres; `-inf` for a continuous joint).
    pub lower: f64,
    /// Upper limit (radians or metres; `+inf` for a continuous joint).
    pub upper: f64,
    /// Actuator force/torque limit (N or N·m).
    pub effort: f64,
    /// Viscous damping (N·m·s/rad or N·s/m).
    pub damping: f64,
    /// Set when this joint follows another one instead of having its own motor.
    pub mimic: Option<Mimic>,
}

impl Joint {
    /// Clamps a value into the joint's range.
    pub fn clamp(&self, value: f64) -> f64 {
        value.clamp(self.lower, self.upper)
    }
}

/// A collision primitive in its link's frame. Capsules, boxes, spheres and cylinders have
/// analytic distances; a URDF mesh becomes the convex hull of its vertices.
#[derive(Clone, Debug, Serialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Primitive {
    /// A ball.
    Sphere {
        /// Centre (m).
        center: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// All points within `radius` of the segment `a`–`b`.
    Capsule {
        /// First end of the axis segment (m).
        a: Point3<f64>,
        /// Second end of the axis segment (m).
        b: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// An oriented box.
    Cuboid {
        /// Pose of the box centre in the link frame.
        pose: Isometry3<f64>,
        /// Half extents along the box axes (m).
        half_extents: Vector3<f64>,
    },
    /// A cylinder along the z axis of `pose`.
    Cylinder {
        /// Pose of the cylinder centre in the link frame.
        pose: Isometry3<f64>,
        /// Radius (m).
        radius: f64,
        /// Half the length (m).
        half_length: f64,
    },
    /// The convex hull of a mesh's vertices (link frame, scaled).
    ConvexHull {
        /// Hull vertices (m).
        points: Vec<Point3<f64>>,
    },
}

impl Primitive {
    /// The point of this primitive, on a link at world pose `pose`, with the lowest world z:
    /// what the table energy pulls up and the table-penetration metric measures.
    ///
    /// The lowest point of a rigid convex body moves, to first order, like the body point that is
    /// lowest now (the envelope theorem), so the table energy's gradient treats it as a point
    /// fixed to the link.
    #[must_use]
    pub fn lowest_point(&self, pose: &Isometry3<f64>) -> Point3<f64> {
        let down = -Vector3::z();
        match self {
            Primitive::Sphere { center, radius } => pose * center + down * *radius,
            Primitive::Capsule { a, b, radius } => {
                let (a, b) = (pose * a, pose * b);
                (if a.z <= b.z { a } else { b }) + down * *radius
            }
            Primitive::Cuboid { pose: local, half_extents } => {
                let world = pose * local;
                let axes = world.rotation.to_rotation_matrix();
                // Along each box axis, the half that points down.
                let offset = (0..3)
                    .map(|k| {
                        let axis = axes.matrix().column(k).into_owned();
                        axis * (-axis.z.signum() * half_extents[k])
                    })
                    .sum::<Vector3<f64>>();
                Point3::from(world.translation.vector + offset)
            }
            Primitive::Cylinder { pose: local, radius, half_length } => {
                let world = pose * local;
                let axis = world.rotation * Vector3::z();
                let cap = Point3::from(world.translation.vector) - axis * (axis.z.signum() * half_length);
                // The rim point below the lower cap's centre: `down` without its axial part.
                let radial = down - axis * down.dot(&axis);
                let norm = radial.norm();
                if norm > 0.0 { cap + radial * (*radius / norm) } else { cap }
            }
            Primitive::ConvexHull { points } => points
                .iter()
                .map(|q| pose * q)
                .min_by(|a, b| a.z.total_cmp(&b.z))
                .unwrap_or_else(|| Point3::from(pose.translation.vector)),
        }
    }
}

/// A rigid body of the hand.
#[derive(Clone, Debug, Serialize)]
pub struct Link {
    /// Name as in the URDF.
    pub name: String,
    /// Index of the parent link; `None` only for the root (index 0).
    pub parent: Option<usize>,
    /// Pose of this link in its parent's frame when its joint is at zero.
    pub origin: Isometry3<f64>,
    /// The movable joint between the parent and this link (`None`: fixed or root).
    pub joint: Option<usize>,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the link frame (m).
    pub center_of_mass: Point3<f64>,
    /// Inertia tensor about the centre of mass, in the link frame (kg·m²).
    pub inertia: Matrix3<f64>,
    /// Collision geometry.
    pub collision: Vec<Primitive>,
}

/// A hand: a tree of links rooted at the palm, its movable joints in depth-first order, plus
/// the six floating root degrees of freedom that code (not the URDF) adds.
#[derive(Clone, Debug, Serialize)]
pub struct HandModel {
    /// The robot's name from the URDF.
    pub name: String,
    /// Links in depth-first order (parents before children); `links[0]` is the root.
    pub links: Vec<Link>,
    /// Movable joints in the same depth-first order.
    pub joints: Vec<Joint>,
}

/// Names of the six root degrees of freedom, in the order they are actuated: translation
/// along world x, y, z (m) and rotation about x, y, z (rad).
pub const ROOT_DOF_NAMES: [&str; 6] = ["root_x", "root_y", "root_z", "root_rx", "root_ry", "root_rz"];

impl HandModel {
    /// The bundled ShadowHand (22 finger joints, palm root), parsed from the URDF shipped in
    /// `common/assets/shadow_hand.urdf`.
    pub fn shadow_hand() -> Self {
        crate::hand::urdf::parse_urdf(SHADOW_HAND_URDF, "<bundled shadow_hand.urdf>".as_ref(), None)
            .expect("the bundled ShadowHand URDF is valid (tested)")
    }

    /// Number of movable joints (22 for the ShadowHand).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Result<usize, crate::hand::HandError> {
        self.links.iter().position(|l| l.name == name).ok_or_else(|| crate::hand::HandError::UnknownName {
            kind: "link",
            name: name.to_owned(),
            known: join_names(self.links.iter().map(|l| l.name.as_str())),
        })
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Result<usize, crate::hand::HandError> {
        self.joints.iter().position(|j| j.name == name).ok_or_else(|| crate::hand::HandError::UnknownName {
            kind: "joint",
            name: name.to_owned(),
            known: join_names(self.joints.iter().map(|j| j.name.as_str())),
        })
    }

    /// Joint values drawn uniformly within the limits (continuous joints in [−π, π]), for
    /// tests, benchmarks and random initial poses.
    pub fn sample_joints(&self, rng: &mut impl rand::Rng) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| match j.kind {
                JointKind::Continuous => rng.random_range(-std::f64::consts::PI..=std::f64::consts::PI),
                _ => rng.random_range(j.lower..=j.upper),
            })
            .collect()
    }

    /// Name of a link's parent link (`None` for the root).
    pub fn parent_name(&self, link: usize) -> Option<&str> {
        self.links[link].parent.map(|p| self.links[p].name.as_str())
    }
}

pub(crate) fn join_names<'a>(names: impl Iterator<Item = &'a str>) -> String {
    names.collect::<Vec<_>>().join(", ")
}

/// The bundled ShadowHand URDF text.
pub const SHADOW_HAND_URDF: &str = include_str!("../../assets/shadow_hand.urdf");

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    /// Each primitive's lowest point is no higher than any of many points sampled on it.
    #[test]
    fn lowest_points_are_lowest() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.4, -0.9, 1.3),
        );
        let local = Isometry3::from_parts(
            Translation3::new(0.01, 0.0, 0.02),
            UnitQuaternion::from_euler_angles(0.2, 0.5, 0.0),
        );
        let prims = [
            Primitive::Sphere { center: Point3::new(0.0, 0.01, 0.0), radius: 0.02 },
            Primitive::Capsule { a: Point3::origin(), b: Point3::new(0.0, 0.0, 0.05), radius: 0.01 },
            Primitive::Cuboid { pose: local, half_extents: Vector3::new(0.03, 0.01, 0.02) },
            Primitive::Cylinder { pose: local, radius: 0.02, half_length: 0.03 },
        ];
        for p in &prims {
            let low = p.lowest_point(&pose).z;
            let hand_to_world = pose;
            // Dense samples of each surface, by its own parametrisation.
            let samples: Vec<Point3<f64>> = sample_surface(p);
            let min = samples.iter().map(|q| (hand_to_world * q).z).fold(f64::INFINITY, f64::min);
            assert!(low <= min + 1e-12 && low > min - 2e-4, "{p:?}: {low} vs sampled {min}");
        }
    }

    fn sample_surface(p: &Primitive) -> Vec<Point3<f64>> {
        let n = 60;
        let angles = |i: usize| i as f64 / n as f64 * std::f64::consts::TAU;
        let sphere = |c: Point3<f64>, r: f64| {
            (0..n).flat_map(move |i| {
                (0..n).map(move |j| {
                    let (t, f) = (angles(i) / 2.0, angles(j));
                    c + Vector3::new(t.sin() * f.cos(), t.sin() * f.sin(), t.cos()) * r
                })
            })
        };
        match p {
            Primitive::Sphere { center, radius } => sphere(*center, *radius).collect(),
            Primitive::Capsule { a, b, radius } => sphere(*a, *radius).chain(sphere(*b, *radius)).collect(),
            Primitive::Cuboid { pose, half_extents } => (0..8)
                .map(|i| {
                    let s = |k: usize| if i >> k & 1 == 1 { 1.0 } else { -1.0 };
                    pose * Point3::new(s(0) * half_extents.x, s(1) * half_extents.y, s(2) * half_extents.z)
                })
                .collect(),
            Primitive::Cylinder { pose, radius, half_length } => (0..n)
                .flat_map(|i| {
                    [-1.0, 1.0].map(|s| {
                        pose * Point3::new(
                            radius * angles(i).cos(),
                            radius * angles(i).sin(),
                            s * half_length,
                        )
                    })
                })
                .collect(),
            Primitive::ConvexHull { points } => points.clone(),
        }
    }
}
