//! Smooth closed parametric solids: spheres, ellipsoids, superellipsoids and tori.

use nalgebra::{Point3, Vector3};
use rand::Rng;

use super::surface::{capped_rings, tube};
use crate::objects::mesh::Mesh;

/// Rings between the poles and points per ring of the smooth solids: fine enough that a
/// 2048-point cloud and a 64³ voxelisation see a smooth surface.
const RINGS: u32 = 24;
const SEGMENTS: u32 = 48;

/// `sign(t) |t|^e`, the signed power superquadrics are made of.
fn signed_pow(t: f32, e: f32) -> f32 {
    t.signum() * t.abs().powf(e)
}

/// The superellipsoid with half-axes `axes` and shape exponents `e1` (latitude) and `e2`
/// (longitude): 1 is an ellipsoid, towards 0 a box, 2 a double cone, above 2 pinched and
/// star-like (concave).
fn superellipsoid_mesh(axes: Vector3<f32>, e1: f32, e2: f32) -> Mesh {
    let point = |eta: f32, omega: f32| {
        let c = signed_pow(eta.cos(), e1);
        Point3::new(
            axes.x * c * signed_pow(omega.cos(), e2),
            axes.y * c * signed_pow(omega.sin(), e2),
            axes.z * signed_pow(eta.sin(), e1),
        )
    };
    let rings: Vec<Vec<_>> = (1..RINGS)
        .map(|i| {
            let eta = -std::f32::consts::FRAC_PI_2 + std::f32::consts::PI * i as f32 / RINGS as f32;
            (0..SEGMENTS).map(|j| point(eta, std::f32::consts::TAU * j as f32 / SEGMENTS as f32)).collect()
        })
        .collect();
    capped_rings(Point3::new(0.0, 0.0, -axes.z), &rings, Point3::new(0.0, 0.0, axes.z))
}

/// A ball: a UV sphere of 8 to 24 rings and 12 to 48 points per ring, from visibly faceted to
/// smooth, each vertex moved along its own ray by up to 3% of the radius (dents, moulding
/// seams). Canonicalised, every sphere is the same unit ball, so the tessellation and the dents
/// are what make its instances differ. Moving vertices along their rays keeps the surface
/// star-shaped about the centre: it stays closed and cannot fold over itself.
pub(super) fn sphere(rng: &mut impl Rng) -> Mesh {
    use std::f32::consts::{FRAC_PI_2, PI, TAU};
    let ring_count = rng.random_range(8..=RINGS);
    let segments = rng.random_range(12..=SEGMENTS);
    let dent = rng.random_range(0.0..0.03f32);
    let mut on_ray = |d: Vector3<f32>| Point3::from(d * (1.0 + dent * rng.random_range(-1.0..=1.0f32)));
    let bottom = on_ray(-Vector3::z());
    let rings: Vec<Vec<_>> = (1..ring_count)
        .map(|i| {
            let eta = -FRAC_PI_2 + PI * i as f32 / ring_count as f32;
            (0..segments)
                .map(|j| {
                    let omega = TAU * j as f32 / segments as f32;
                    on_ray(Vector3::new(eta.cos() * omega.cos(), eta.cos() * omega.sin(), eta.sin()))
                })
                .collect()
        })
        .collect();
    let top = on_ray(Vector3::z());
    capped_rings(bottom, &rings, top)
}

/// An ellipsoid with axis ratios up to 1:2.5, near-spheres included.
pub(super) fn ellipsoid(rng: &mut impl Rng) -> Mesh {
    let axes = Vector3::from_fn(|_, _| rng.random_range(0.4..1.0));
    superellipsoid_mesh(axes, 1.0, 1.0)
}

/// A superellipsoid: boxy, cushion-like, diamond-like or star-like by its exponents.
pub(super) fn superellipsoid(rng: &mut impl Rng) -> Mesh {
    let axes = Vector3::from_fn(|_, _| rng.random_range(0.5..1.0));
    superellipsoid_mesh(axes, rng.random_range(0.3..2.6), rng.random_range(0.3..2.6))
}

/// A ring torus, from a thin ring to a fat doughnut, with a slightly elliptic section.
pub(super) fn torus(rng: &mut impl Rng) -> Mesh {
    let major = 1.0;
    let minor = rng.random_range(0.15..0.5);
    let flatten = rng.random_range(0.7..1.0);
    let path: Vec<_> = (0..SEGMENTS)
        .map(|j| {
            let phi = std::f32::consts::TAU * j as f32 / SEGMENTS as f32;
            Point3::new(major * phi.cos(), major * phi.sin(), 0.0)
        })
        .collect();
    tube(&path, true, Vector3::z(), [minor, minor * flatten], RINGS)
}
