//! The hand's signed distance on the CPU (§A "Hand SDF Calculation"): every point taken into
//! each link's frame by the link poses from forward kinematics, an analytic distance to each
//! capsule, box, sphere or cylinder, the minimum over all of them.
//!
//! Sign: negative inside the hand, positive outside; the gradient is the unit direction in which
//! the distance grows (world frame). The differentiable twin is [`crate::hand::TensorHand`].

use nalgebra::{Isometry3, Point3, Vector3, convert};
use rayon::prelude::*;

use super::HandError;
use super::error::check_len as check;
use super::model::{HandModel, Primitive};

/// The hand's collision primitives, ready for distance queries in f32.
#[derive(Clone, Debug)]
pub struct HandSdf {
    primitives: Vec<LinkShape>,
    links: usize,
}

#[derive(Clone, Debug)]
struct LinkShape {
    link: usize,
    shape: Shape,
    /// Bounding sphere in the link frame: lets a query skip shapes that cannot be nearest.
    bound_center: Point3<f32>,
    bound_radius: f32,
}

#[derive(Clone, Debug)]
enum Shape {
    Sphere { center: Point3<f32>, radius: f32 },
    Capsule { a: Point3<f32>, axis: Vector3<f32>, inv_len2: f32, radius: f32 },
    Cuboid { to_local: Isometry3<f32>, half: Vector3<f32> },
    Cylinder { to_local: Isometry3<f32>, radius: f32, half_length: f32 },
    Hull(super::mesh_hull::Hull),
}

/// Per-hand scratch: the inverse link poses and the shapes' world bounding spheres.
struct Frame {
    to_link: Vec<Isometry3<f32>>,
    bounds: Vec<Point3<f32>>,
}

impl HandSdf {
    /// Collects the model's collision primitives. Fails only for a convex-hull primitive whose
    /// points span no volume (URDF loading never produces one).
    pub fn new(model: &HandModel) -> Result<Self, HandError> {
        let mut primitives = Vec::new();
        for (link, l) in model.links.iter().enumerate() {
            for p in &l.collision {
                primitives.push(LinkShape::new(link, p).ok_or_else(|| {
                    HandError::Unsupported(format!("link {:?}: a convex hull without volume", l.name))
                })?);
            }
        }
        Ok(Self { primitives, links: model.links.len() })
    }

    /// Number of primitives over all links.
    pub fn primitive_count(&self) -> usize {
        self.primitives.len()
    }

    /// Signed distance of `points` to one hand whose link poses are `poses` (from
    /// [`crate::hand::Kinematics::forward`]). `grad`, when given, receives ∂d/∂point.
    pub fn distances(
        &self,
        poses: &[Isometry3<f32>],
        points: &[Point3<f32>],
        out: &mut [f32],
        grad: Option<&mut [Vector3<f32>]>,
    ) -> Result<(), HandError> {
        check("link poses", self.links, poses.len())?;
        check("distances", points.len(), out.len())?;
        if let Some(g) = &grad {
            check("gradients", points.len(), g.len())?;
        }
        let frame = self.frame(poses);
        match grad {
            Some(grad) => {
                for ((p, d), g) in points.iter().zip(out.iter_mut()).zip(grad.iter_mut()) {
                    (*d, *g) = self.nearest(&frame, p);
                }
            }
            None => {
                for (p, d) in points.iter().zip(out.iter_mut()) {
                    *d = self.nearest(&frame, p).0;
                }
            }
        }
        Ok(())
    }

    /// Signed distances of the same `points` to each of B hands: `poses` holds B×links poses,
    /// `out` receives B×P distances (row per hand). Spread over rayon's pool.
    pub fn distances_batch(
        &self,
        poses: &[Isometry3<f32>],
        points: &[Point3<f32>],
        out: &mut [f32],
    ) -> Result<(), HandError> {
        if self.links == 0 || !poses.len().is_multiple_of(self.links) {
            return Err(HandError::Shape {
                what: "link poses (batch × links)",
                expected: self.links,
                got: poses.len(),
            });
        }
        let b = poses.len() / self.links;
        check("distances (batch × points)", b * points.len(), out.len())?;
        if points.is_empty() {
            return Ok(());
        }
        out.par_chunks_mut(points.len()).zip(poses.par_chunks(self.links)).for_each(|(row, hand)| {
            let frame = self.frame(hand);
            for (p, d) in points.iter().zip(row.iter_mut()) {
                *d = self.nearest(&frame, p).0;
            }
        });
        Ok(())
    }

    fn frame(&self, poses: &[Isometry3<f32>]) -> Frame {
        let to_link: Vec<Isometry3<f32>> = poses.iter().map(Isometry3::inverse).collect();
        let bounds = self.primitives.iter().map(|s| poses[s.link] * s.bound_center).collect();
        Frame { to_link, bounds }
    }

    /// Distance and gradient to the nearest primitive.
    fn nearest(&self, frame: &Frame, p: &Point3<f32>) -> (f32, Vector3<f32>) {
        let mut best = (f32::INFINITY, Vector3::zeros(), 0usize);
        for (i, shape) in self.primitives.iter().enumerate() {
            // The bounding sphere gives a lower bound on the distance to the shape.
            if (p - frame.bounds[i]).norm() - shape.bound_radius >= best.0 {
                continue;
            }
            let local = frame.to_link[shape.link] * p;
            let (d, g) = shape.shape.distance(&local);
            if d < best.0 {
                best = (d, g, shape.link);
            }
        }
        let (d, g, link) = best;
        // The gradient was found in the link frame; rotate it back to the world.
        (d, frame.to_link[link].rotation.inverse() * g)
    }
}

impl LinkShape {
    fn new(link: usize, p: &Primitive) -> Option<Self> {
        let (shape, bound_center, bound_radius) = match p {
            Primitive::Sphere { center, radius } => {
                let c: Point3<f32> = convert(*center);
                (Shape::Sphere { center: c, radius: *radius as f32 }, c, *radius as f32)
            }
            Primitive::Capsule { a, b, radius } => {
                let (a, b): (Point3<f32>, Point3<f32>) = (convert(*a), convert(*b));
                let axis = b - a;
                let r = *radius as f32;
                let shape = Shape::Capsule {
                    a,
                    axis,
                    inv_len2: 1.0 / axis.norm_squared().max(f32::MIN_POSITIVE),
                    radius: r,
                };
                (shape, nalgebra::center(&a, &b), axis.norm() / 2.0 + r)
            }
            Primitive::Cuboid { pose, half_extents } => {
                let pose: Isometry3<f32> = convert(*pose);
                let half: Vector3<f32> = convert(*half_extents);
                (
                    Shape::Cuboid { to_local: pose.inverse(), half },
                    Point3::from(pose.translation.vector),
                    half.norm(),
                )
            }
            Primitive::Cylinder { pose, radius, half_length } => {
                let pose: Isometry3<f32> = convert(*pose);
                let (r, h) = (*radius as f32, *half_length as f32);
                let shape = Shape::Cylinder { to_local: pose.inverse(), radius: r, half_length: h };
                (shape, Point3::from(pose.translation.vector), (r * r + h * h).sqrt())
            }
            Primitive::ConvexHull { points } => {
                let hull = super::mesh_hull::Hull::new(points)?;
                let (c, r) = hull.bounding_sphere();
                (Shape::Hull(hull), c, r)
            }
        };
        Some(Self { link, shape, bound_center, bound_radius })
    }
}

impl Shape {
    /// Signed distance and its gradient, for a point in the link frame.
    fn distance(&self, p: &Point3<f32>) -> (f32, Vector3<f32>) {
        match self {
            Shape::Sphere { center, radius } => away(p - center, *radius),
            Shape::Capsule { a, axis, inv_len2, radius } => {
                let t = ((p - a).dot(axis) * inv_len2).clamp(0.0, 1.0);
                away(p - (a + axis * t), *radius)
            }
            Shape::Cuboid { to_local, half } => {
                let (d, g) = box_distance(&(to_local * p).coords, half);
                (d, to_local.rotation.inverse() * g)
            }
            Shape::Cylinder { to_local, radius, half_length } => {
                let q = to_local * p;
                let radial = Vector3::new(q.x, q.y, 0.0);
                let r = radial.norm();
                let dr = r - radius;
                let dz = q.z.abs() - half_length;
                let radial_dir = if r > 0.0 { radial / r } else { Vector3::x() };
                let axial_dir = Vector3::z() * q.z.signum();
                let g = if dr > 0.0 && dz > 0.0 {
                    let v = radial_dir * dr + axial_dir * dz;
                    return (v.norm(), to_local.rotation.inverse() * v.normalize());
                } else if dr > dz {
                    radial_dir
                } else {
                    axial_dir
                };
                (dr.max(dz), to_local.rotation.inverse() * g)
            }
            Shape::Hull(hull) => hull.distance(p),
        }
    }
}

/// Distance `|v| − radius` with gradient `v / |v|` (any unit vector on the axis itself).
fn away(v: Vector3<f32>, radius: f32) -> (f32, Vector3<f32>) {
    let n = v.norm();
    let g = if n > 0.0 { v / n } else { Vector3::x() };
    (n - radius, g)
}

/// Signed distance to an axis-aligned box centred at the origin, with its gradient.
fn box_distance(p: &Vector3<f32>, half: &Vector3<f32>) -> (f32, Vector3<f32>) {
    let q = p.abs() - half;
    let outside = q.map(|v| v.max(0.0));
    let n = outside.norm();
    if n > 0.0 {
        (n, outside.component_mul(&p.map(f32::signum)) / n)
    } else {
        let axis = q.imax();
        let mut g = Vector3::zeros();
        g[axis] = p[axis].signum();
        (q[axis], g)
    }
}
