//! Canonicalisation into the unit sphere, and the paper's object scales.

use nalgebra::{Point3, Vector3};

use super::check::check;
use super::error::{ObjectError, Result};
use super::mesh::Mesh;

/// The object scales of UniDexGrasp §A: each canonical object is used at each of these
/// bounding-sphere radii, in metres.
pub const SCALES: [f32; 5] = [0.06, 0.08, 0.10, 0.12, 0.15];

/// A sphere enclosing a set of points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundingSphere {
    /// Centre.
    pub center: Point3<f32>,
    /// Radius: the largest distance from `center` to any of the points.
    pub radius: f32,
}

/// An enclosing sphere by Ritter's algorithm (1990): within a few percent of the minimal one
/// (exact for boxes and symmetric solids), in two passes over the points. The radius is then
/// tightened to the farthest point, so at least one point lies exactly on the sphere. An empty
/// slice gives the zero sphere at the origin.
#[must_use]
pub fn bounding_sphere(points: &[Point3<f32>]) -> BoundingSphere {
    let Some(&first) = points.first() else {
        return BoundingSphere { center: Point3::origin(), radius: 0.0 };
    };
    let farthest_from = |q: Point3<f32>| {
        points
            .iter()
            .copied()
            .max_by(|a, b| (a - q).norm_squared().total_cmp(&(b - q).norm_squared()))
            .unwrap_or(q)
    };
    // Seed with a near-diameter, then grow to take in every point left outside.
    let a = farthest_from(first);
    let b = farthest_from(a);
    let mut center: Vector3<f64> = (a.coords.cast::<f64>() + b.coords.cast::<f64>()) / 2.0;
    let mut radius = (b - a).cast::<f64>().norm() / 2.0;
    for p in points {
        let d = p.coords.cast::<f64>() - center;
        let dist = d.norm();
        if dist > radius {
            let grown = (radius + dist) / 2.0;
            center += d * ((grown - radius) / dist);
            radius = grown;
        }
    }
    let center = Point3::from(center.cast::<f32>());
    let radius = points.iter().map(|p| (p - center).norm()).fold(0.0, f32::max);
    BoundingSphere { center, radius }
}

/// The mesh moved and scaled so its bounding sphere is the unit sphere at the origin: every
/// vertex within distance 1 of the origin and the farthest exactly at 1. Scale it by one of
/// [`SCALES`] for metres. A mesh that fails [`check`] is refused.
pub fn canonicalize(mesh: &Mesh) -> Result<Mesh> {
    check(mesh).map_err(ObjectError::Degenerate)?;
    let sphere = bounding_sphere(&mesh.vertices);
    let inv = 1.0 / sphere.radius;
    Ok(mesh.clone().map_points(|p| Point3::from((p - sphere.center) * inv)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_corners_give_the_exact_sphere() {
        let corners: Vec<_> = (0..8)
            .map(|i| Point3::new([1.0, 3.0][i & 1], [-2.0, 2.0][(i >> 1) & 1], [0.0, 1.0][i >> 2]))
            .collect();
        let s = bounding_sphere(&corners);
        assert!((s.center - Point3::new(2.0, 0.0, 0.5)).norm() < 1e-5);
        assert!((s.radius - (1.0f32 + 4.0 + 0.25).sqrt()).abs() < 1e-5);
    }

    #[test]
    fn every_point_is_enclosed() {
        let pts: Vec<_> = (0..200)
            .map(|i| {
                let t = i as f32 * 0.37;
                Point3::new(t.sin() * 3.0, (t * 1.7).cos(), (t * 0.3).sin() * 0.5 + 4.0)
            })
            .collect();
        let s = bounding_sphere(&pts);
        assert!(pts.iter().all(|p| (p - s.center).norm() <= s.radius * (1.0 + 1e-6)));
        // Never more than the naive sphere about the centroid would need, and not far from
        // half the largest pairwise distance (a lower bound on the minimal radius).
        let half_diameter =
            pts.iter().flat_map(|a| pts.iter().map(move |b| (a - b).norm())).fold(0.0, f32::max) / 2.0;
        assert!(s.radius <= 1.2 * half_diameter, "{} vs {}", s.radius, half_diameter);
    }

    #[test]
    fn degenerate_meshes_are_refused() {
        let point = Mesh::new(vec![Point3::origin(); 3], vec![[0, 1, 2]]);
        assert!(canonicalize(&point).is_err());
    }

    #[test]
    fn scales_are_the_papers() {
        assert_eq!(SCALES, [0.06, 0.08, 0.10, 0.12, 0.15]);
    }
}
