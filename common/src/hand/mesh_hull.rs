//! Mesh collision geometry of a user's URDF: the convex hull of the (scaled, placed) mesh
//! vertices, with parry answering distance queries.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Vector3, convert};
use parry3d::query::PointQuery;
use parry3d::shape::ConvexPolyhedron;

use crate::glam_bridge::{point_from_glam, point_to_glam};

/// A convex hull for SDF queries (f32, link frame).
#[derive(Clone, Debug)]
pub struct Hull(ConvexPolyhedron);

impl Hull {
    /// The hull of `points`; `None` when they span no volume.
    pub fn new(points: &[Point3<f64>]) -> Option<Self> {
        let pts: Vec<_> = points.iter().map(|p| point_to_glam(&convert(*p))).collect();
        ConvexPolyhedron::from_convex_hull(&pts).map(Self)
    }

    /// Centre and radius of a sphere that contains the hull.
    pub fn bounding_sphere(&self) -> (Point3<f32>, f32) {
        let points: Vec<Point3<f32>> = self.0.points().iter().map(|v| point_from_glam(*v)).collect();
        let center = points.iter().fold(Point3::origin(), |c, p| c + p.coords) / points.len().max(1) as f32;
        let radius = points.iter().map(|p| (p - center).norm()).fold(0.0, f32::max);
        (center, radius)
    }

    /// Signed distance and gradient of a link-frame point (negative inside).
    pub fn distance(&self, p: &Point3<f32>) -> (f32, Vector3<f32>) {
        let proj = self.0.project_local_point(point_to_glam(p), false);
        let v = p - point_from_glam(proj.point);
        let n = v.norm();
        let dir = if n > 0.0 { v / n } else { Vector3::x() };
        if proj.is_inside { (-n, -dir) } else { (n, dir) }
    }
}

/// Hull vertices (link frame, metres) of the mesh at `file`, scaled per axis and placed by the
/// collision origin `pose`. The error is a sentence about the mesh.
pub fn hull_points(
    file: &Path,
    scale: &Vector3<f64>,
    pose: &Isometry3<f64>,
) -> Result<Vec<Point3<f64>>, String> {
    let mesh = crate::objects::load_mesh(file).map_err(|e| e.to_string())?;
    let placed: Vec<_> = mesh
        .vertices
        .iter()
        .map(|v| {
            let p: Point3<f64> = convert(*v);
            let p = pose * Point3::from(p.coords.component_mul(scale));
            point_to_glam(&convert(p))
        })
        .collect();
    let hull = ConvexPolyhedron::from_convex_hull(&placed)
        .ok_or("its vertices span no volume (flat or degenerate)")?;
    Ok(hull.points().iter().map(|v| convert(point_from_glam(*v))).collect())
}
