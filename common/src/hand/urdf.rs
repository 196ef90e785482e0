//! URDF → [`HandModel`]: parsing with urdf-rs, then every check a simulator would otherwise
//! trip over later, each reported with the file, the element and the problem.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::HandError;
use super::model::{HandModel, Joint, JointKind, Link, Mimic, Primitive, join_names};

/// Loads a hand from a URDF file. Mesh paths are resolved relative to the file's folder
/// (`package://` prefixes are stripped the same way).
pub fn load_urdf(path: &Path) -> Result<HandModel, HandError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| HandError::Unreadable { path: path.to_owned(), reason: e.to_string() })?;
    parse_urdf(&text, path, path.parent())
}

/// Parses URDF text. `path` only labels errors; `base_dir` resolves relative mesh paths.
pub fn parse_urdf(text: &str, path: &Path, base_dir: Option<&Path>) -> Result<HandModel, HandError> {
    let robot = urdf_rs::read_from_string(text)
        .map_err(|e| HandError::Unreadable { path: path.to_owned(), reason: e.to_string() })?;
    Builder { path, base_dir, robot: &robot }.build()
}

struct Builder<'a> {
    path: &'a Path,
    base_dir: Option<&'a Path>,
    robot: &'a urdf_rs::Robot,
}

impl Builder<'_> {
    fn invalid(&self, element: String, problem: impl Into<String>) -> HandError {
        HandError::Invalid { path: self.path.to_owned(), element, problem: problem.into() }
    }

    fn build(&self) -> Result<HandModel, HandError> {
        let robot = self.robot;
        if robot.links.is_empty() {
            return Err(self.invalid("robot".into(), "has no <link>"));
        }
        let mut link_ids = HashMap::new();
        for (i, link) in robot.links.iter().enumerate() {
            if link_ids.insert(link.name.as_str(), i).is_some() {
                return Err(self.invalid(format!("link {:?}", link.name), "is defined twice"));
            }
        }
        // For each URDF link: the URDF joint whose child it is.
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        let mut joint_names = HashMap::new();
        for (j, joint) in robot.joints.iter().enumerate() {
            let element = format!("joint {:?}", joint.name);
            if joint_names.insert(joint.name.as_str(), j).is_some() {
                return Err(self.invalid(element, "is defined twice"));
            }
            let parent = *link_ids.get(joint.parent.link.as_str()).ok_or_else(|| {
                self.invalid(element.clone(), format!("parent link {:?} is not defined", joint.parent.link))
            })?;
            let child = *link_ids.get(joint.child.link.as_str()).ok_or_else(|| {
                self.invalid(element.clone(), format!("child link {:?} is not defined", joint.child.link))
            })?;
            if let Some(other) = parent_joint[child] {
                return Err(self.invalid(
                    element,
                    format!(
                        "link {:?} already has parent joint {:?}; a link has one parent",
                        joint.child.link, robot.joints[other].name
                    ),
                ));
            }
            parent_joint[child] = Some(j);
            children[parent].push(child);
        }
        let roots: Vec<usize> = (0..robot.links.len()).filter(|&l| parent_joint[l].is_none()).collect();
        let root = match roots.as_slice() {
            [root] => *root,
            [] => return Err(self.cycle_error(&parent_joint, 0)),
            many => {
                return Err(self.invalid(
                    "robot".into(),
                    format!(
                        "has {} root links ({}); a hand is one tree",
                        many.len(),
                        join_names(many.iter().map(|&l| robot.links[l].name.as_str()))
                    ),
                ));
            }
        };

        // Depth-first from the root, children in file order: this fixes the joint order
        // (FFJ3..FFJ0, MFJ3.. for the ShadowHand) that every array in unidex uses.
        let mut order = Vec::with_capacity(robot.links.len());
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            order.push(l);
            stack.extend(children[l].iter().rev());
        }
        if order.len() != robot.links.len() {
            let unreached = (0..robot.links.len()).find(|l| !order.contains(l)).unwrap_or(0);
            return Err(self.cycle_error(&parent_joint, unreached));
        }
        let new_index: HashMap<usize, usize> = order.iter().enumerate().map(|(n, &l)| (l, n)).collect();

        let mut links = Vec::with_capacity(order.len());
        let mut joints: Vec<Joint> = Vec::new();
        let mut joint_of_urdf = HashMap::new();
        let mut pending_mimics = Vec::new();
        for &l in &order {
            let ul = &robot.links[l];
            let (parent, origin, joint) = match parent_joint[l] {
                None => (None, Isometry3::identity(), None),
                Some(j) => {
                    let uj = &robot.joints[j];
                    let origin = self.pose(&uj.origin, format!("joint {:?} <origin>", uj.name))?;
                    let movable = self.joint(uj, links.len())?;
                    let index = movable.map(|m| {
                        joint_of_urdf.insert(uj.name.as_str(), joints.len());
                        if let Some(mimic) = &uj.mimic {
                            pending_mimics.push((joints.len(), mimic.clone()));
                        }
                        joints.push(m);
                        joints.len() - 1
                    });
                    (Some(new_index[&link_ids[uj.parent.link.as_str()]]), origin, index)
                }
            };
            links.push(self.link(ul, parent, origin, joint)?);
        }
        for (j, mimic) in pending_mimics {
            let element = format!("joint {:?} <mimic>", joints[j].name);
            let leader = *joint_of_urdf.get(mimic.joint.as_str()).ok_or_else(|| {
                self.invalid(element.clone(), format!("joint {:?} is not a movable joint", mimic.joint))
            })?;
            if leader == j || joints[leader].mimic.is_some() {
                return Err(self.invalid(element, "must follow a joint that has its own motor"));
            }
            let multiplier = mimic.multiplier.unwrap_or(1.0);
            let offset = mimic.offset.unwrap_or(0.0);
            if !multiplier.is_finite() || !offset.is_finite() {
                return Err(self.invalid(element, "multiplier and offset must be finite"));
            }
            joints[j].mimic = Some(Mimic { leader, multiplier, offset });
        }
        Ok(HandModel { name: robot.name.clone(), links, joints })
    }

    fn cycle_error(&self, parent_joint: &[Option<usize>], start: usize) -> HandError {
        let robot = self.robot;
        let mut chain = vec![start];
        let mut at = start;
        while let Some(j) = parent_joint[at] {
            at = robot.links.iter().position(|l| l.name == robot.joints[j].parent.link).unwrap_or(at);
            if let Some(pos) = chain.iter().position(|&c| c == at) {
                let cycle: Vec<&str> = chain[pos..]
                    .iter()
                    .chain(std::iter::once(&at))
                    .map(|&c| robot.links[c].name.as_str())
                    .collect();
                return self.invalid(
                    format!("link {:?}", robot.links[at].name),
                    format!("is part of a cycle: {}", cycle.join(" -> ")),
                );
            }
            chain.push(at);
        }
        self.invalid("robot".into(), "has no root link (every link has a parent): the joints form a cycle")
    }

    /// The movable part of a URDF joint, or `None` for a fixed joint.
    fn joint(&self, uj: &urdf_rs::Joint, link: usize) -> Result<Option<Joint>, HandError> {
        let element = format!("joint {:?}", uj.name);
        let kind = match uj.joint_type {
            urdf_rs::JointType::Fixed => return Ok(None),
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(self.invalid(
                    element,
                    format!(
                        "joint type {other:?} is not supported (use revolute, continuous, prismatic or fixed)"
                    ),
                ));
            }
        };
        let axis = Vector3::from(uj.axis.xyz.0);
        if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-9 {
            return Err(self.invalid(element, format!("axis {:?} is zero or not finite", uj.axis.xyz.0)));
        }
        let limit = &uj.limit;
        let (lower, upper) = if kind == JointKind::Continuous {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            // urdf-rs fills a missing <limit> with zeros (URDF < 1.2) or infinities (1.2).
            let missing =
                limit.lower == 0.0 && limit.upper == 0.0 && limit.effort == 0.0 && limit.velocity == 0.0;
            if missing || !limit.lower.is_finite() || !limit.upper.is_finite() {
                return Err(self.invalid(
                    element,
                    format!("a {kind:?} joint needs <limit lower=.. upper=..> with finite values"),
                ));
            }
            if limit.upper < limit.lower {
                return Err(self.invalid(
                    element,
                    format!("limit upper {} is below lower {}", limit.upper, limit.lower),
                ));
            }
            (limit.lower, limit.upper)
        };
        let effort =
            if limit.effort.is_finite() && limit.effort > 0.0 { limit.effort } else { f64::INFINITY };
        let damping = uj.dynamics.as_ref().map_or(0.0, |d| d.damping);
        if !damping.is_finite() || damping < 0.0 {
            return Err(self.invalid(element, format!("damping {damping} must be finite and non-negative")));
        }
        Ok(Some(Joint {
            name: uj.name.clone(),
            kind,
            link,
            axis: Unit::new_normalize(axis),
            lower,
            upper,
            effort,
            damping,
            mimic: None,
        }))
    }

    fn link(
        &self,
        ul: &urdf_rs::Link,
        parent: Option<usize>,
        origin: Isometry3<f64>,
        joint: Option<usize>,
    ) -> Result<Link, HandError> {
        let element = |what: &str| format!("link {:?} {what}", ul.name);
        let inertial = &ul.inertial;
        let mass = inertial.mass.value;
        if !mass.is_finite() || mass < 0.0 {
            return Err(
                self.invalid(element("<mass>"), format!("mass {mass} must be finite and non-negative"))
            );
        }
        let frame = self.pose(&inertial.origin, element("<inertial><origin>"))?;
        let i = &inertial.inertia;
        let local = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        if !local.iter().all(|v| v.is_finite()) {
            return Err(self.invalid(element("<inertia>"), "values must be finite"));
        }
        let r = frame.rotation.to_rotation_matrix();
        let inertia = r.matrix() * local * r.matrix().transpose();
        let mut collision = Vec::with_capacity(ul.collision.len());
        for (k, c) in ul.collision.iter().enumerate() {
            let what = element(&format!("<collision> #{k}"));
            let pose = self.pose(&c.origin, what.clone())?;
            collision.push(self.primitive(&c.geometry, pose, what)?);
        }
        Ok(Link {
            name: ul.name.clone(),
            parent,
            origin,
            joint,
            mass,
            center_of_mass: Point3::from(frame.translation.vector),
            inertia,
            collision,
        })
    }

    fn primitive(
        &self,
        g: &urdf_rs::Geometry,
        pose: Isometry3<f64>,
        element: String,
    ) -> Result<Primitive, HandError> {
        let positive = |v: f64, what: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(self.invalid(element.clone(), format!("{what} {v} must be positive")))
            }
        };
        Ok(match g {
            urdf_rs::Geometry::Sphere { radius } => Primitive::Sphere {
                center: Point3::from(pose.translation.vector),
                radius: positive(*radius, "sphere radius")?,
            },
            urdf_rs::Geometry::Capsule { radius, length } => {
                // URDF capsules are centred on their origin, along its z axis.
                let half = Vector3::z() * (positive(*length, "capsule length")? / 2.0);
                Primitive::Capsule {
                    a: pose * Point3::from(-half),
                    b: pose * Point3::from(half),
                    radius: positive(*radius, "capsule radius")?,
                }
            }
            urdf_rs::Geometry::Box { size } => {
                let [x, y, z] = size.0;
                Primitive::Cuboid {
                    pose,
                    half_extents: Vector3::new(
                        positive(x, "box size x")?,
                        positive(y, "box size y")?,
                        positive(z, "box size z")?,
                    ) / 2.0,
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length } => Primitive::Cylinder {
                pose,
                radius: positive(*radius, "cylinder radius")?,
                half_length: positive(*length, "cylinder length")? / 2.0,
            },
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let file = self.mesh_path(filename);
                let scale = Vector3::from(scale.map_or([1.0; 3], |s| s.0));
                let points =
                    crate::hand::mesh_hull::hull_points(&file, &scale, &pose).map_err(|problem| {
                        self.invalid(element.clone(), format!("mesh {}: {problem}", file.display()))
                    })?;
                Primitive::ConvexHull { points }
            }
        })
    }

    fn mesh_path(&self, filename: &str) -> PathBuf {
        let relative = filename
            .strip_prefix("package://")
            .or_else(|| filename.strip_prefix("file://"))
            .unwrap_or(filename);
        let p = Path::new(relative);
        match self.base_dir {
            Some(base) if p.is_relative() => base.join(p),
            _ => p.to_owned(),
        }
    }

    fn pose(&self, pose: &urdf_rs::Pose, element: String) -> Result<Isometry3<f64>, HandError> {
        let [x, y, z] = pose.xyz.0;
        let [roll, pitch, yaw] = pose.rpy.0;
        if ![x, y, z, roll, pitch, yaw].iter().all(|v| v.is_finite()) {
            return Err(
                self.invalid(element, format!("xyz {:?} rpy {:?} must be finite", pose.xyz.0, pose.rpy.0))
            );
        }
        // URDF rpy: fixed-axis roll (x), then pitch (y), then yaw (z) — nalgebra's convention.
        Ok(Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        ))
    }
}
