//! Flat-faced categories: hulls of point sets (box, rounded box, random polytope) and prisms
//! over star-shaped outlines (L, T, cross).

use nalgebra::{Point3, Vector3};
use rand::Rng;

use super::surface::{extrude, fibonacci_sphere};
use crate::objects::error::Result;
use crate::objects::mesh::Mesh;

/// Random half-extents, each in `range`.
fn half_extents(rng: &mut impl Rng, range: std::ops::Range<f32>) -> Vector3<f32> {
    Vector3::from_fn(|_, _| rng.random_range(range.clone()))
}

/// The eight corners of the box `[-h, h]`.
fn corners(h: Vector3<f32>) -> impl Iterator<Item = Point3<f32>> {
    (0..8).map(move |i| {
        let s = |bit: usize| if i >> bit & 1 == 1 { 1.0 } else { -1.0 };
        Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z)
    })
}

/// A cuboid with side ratios up to 1:5 (flat boards to near-cubes).
pub(super) fn cuboid(rng: &mut impl Rng) -> Result<Mesh> {
    Mesh::hull_of(&corners(half_extents(rng, 0.2..1.0)).collect::<Vec<_>>())
}

/// A cuboid whose edges are rounded with radius up to 40% of its smallest half-extent: the
/// hull of a sphere at each corner.
pub(super) fn rounded_box(rng: &mut impl Rng) -> Result<Mesh> {
    let h = half_extents(rng, 0.3..1.0);
    let radius = h.min() * rng.random_range(0.1..0.4);
    let sphere = fibonacci_sphere(48);
    let points: Vec<_> =
        corners(h.add_scalar(-radius)).flat_map(|c| sphere.iter().map(move |d| c + d * radius)).collect();
    Mesh::hull_of(&points)
}

/// The hull of 6 to 40 random points on a random ellipsoid: anything from a lumpy tetrahedron
/// to a near-ellipsoid.
pub(super) fn convex_polytope(rng: &mut impl Rng) -> Result<Mesh> {
    let axes = half_extents(rng, 0.4..1.0);
    let count = rng.random_range(6..=40);
    let mut points = Vec::with_capacity(count);
    while points.len() < count {
        // Rejection sampling in the cube gives uniform directions.
        let d = Vector3::from_fn(|_, _| rng.random_range(-1.0f32..1.0));
        let norm = d.norm();
        if (0.1..=1.0).contains(&norm) {
            points.push(Point3::from((d / norm).component_mul(&axes)));
        }
    }
    Mesh::hull_of(&points)
}

/// An L-shaped bracket: two arms of random length and width, extruded.
pub(super) fn l_shape(rng: &mut impl Rng) -> Result<Mesh> {
    let (a, b) = (rng.random_range(1.0..2.0), rng.random_range(1.0..2.0));
    let (ta, tb) = (rng.random_range(0.25..0.6), rng.random_range(0.25..0.6));
    let outline = [[0.0, 0.0], [a, 0.0], [a, ta], [tb, ta], [tb, b], [0.0, b]];
    // Any point of the corner square sees both arms.
    Ok(extrude(&outline, [tb / 2.0, ta / 2.0], rng.random_range(0.2..0.8)))
}

/// A T: a bar on a stem, extruded.
pub(super) fn t_shape(rng: &mut impl Rng) -> Result<Mesh> {
    let (bar, bar_w) = (rng.random_range(0.8..1.2), rng.random_range(0.2..0.5));
    let (stem, stem_w) = (rng.random_range(0.8..2.0), rng.random_range(0.1..0.3));
    let outline = [
        [-stem_w, 0.0],
        [stem_w, 0.0],
        [stem_w, stem],
        [bar, stem],
        [bar, stem + bar_w],
        [-bar, stem + bar_w],
        [-bar, stem],
        [-stem_w, stem],
    ];
    Ok(extrude(&outline, [0.0, stem + bar_w / 2.0], rng.random_range(0.2..0.6)))
}

/// A plus sign with arms of random lengths and widths, extruded.
pub(super) fn cross(rng: &mut impl Rng) -> Result<Mesh> {
    let (ax, wx) = (rng.random_range(0.6..1.2), rng.random_range(0.1..0.3));
    let (ay, wy) = (rng.random_range(0.6..1.2), rng.random_range(0.1..0.3));
    let outline = [
        [-wy, -ay],
        [wy, -ay],
        [wy, -wx],
        [ax, -wx],
        [ax, wx],
        [wy, wx],
        [wy, ay],
        [-wy, ay],
        [-wy, wx],
        [-ax, wx],
        [-ax, -wx],
        [-wy, -wx],
    ];
    Ok(extrude(&outline, [0.0, 0.0], rng.random_range(0.15..0.5)))
}
