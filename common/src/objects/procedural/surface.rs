//! The few surface builders every procedural category is made from.
//!
//! Most solids here are a stack of rings closed by two poles ([`capped_rings`]): surfaces of
//! revolution ([`revolve`]), parametric ones (superellipsoids), prisms ([`extrude`]) and capped
//! tubes ([`tube`]). A ring is a loop of points counter-clockwise about the direction in which
//! the stack advances; that one convention makes every triangle face outward.

use nalgebra::{Point3, Vector3};

use crate::objects::mesh::Mesh;

/// Triangles joining ring `lower` to the ring `upper` (first-vertex indices), `n` points each.
fn ring_strip(faces: &mut Vec<[u32; 3]>, lower: u32, upper: u32, n: u32) {
    for j in 0..n {
        let k = (j + 1) % n;
        faces.push([lower + j, lower + k, upper + k]);
        faces.push([lower + j, upper + k, upper + j]);
    }
}

/// A closed surface: a fan from `bottom` to the first ring, strips between consecutive rings,
/// a fan from the last ring to `top`. All rings must have the same length (at least 3).
pub(super) fn capped_rings(bottom: Point3<f32>, rings: &[Vec<Point3<f32>>], top: Point3<f32>) -> Mesh {
    let n = rings[0].len() as u32;
    let mut vertices = vec![bottom];
    vertices.extend(rings.iter().flatten());
    let top_index = vertices.len() as u32;
    vertices.push(top);

    let mut faces = Vec::new();
    for j in 0..n {
        faces.push([0, 1 + (j + 1) % n, 1 + j]);
    }
    for r in 0..rings.len() as u32 - 1 {
        ring_strip(&mut faces, 1 + r * n, 1 + (r + 1) * n, n);
    }
    let last = 1 + (rings.len() as u32 - 1) * n;
    for j in 0..n {
        faces.push([top_index, last + j, last + (j + 1) % n]);
    }
    Mesh::new(vertices, faces)
}

/// A closed surface of genus one: strips between consecutive rings, the last joined to the
/// first (a torus).
pub(super) fn looped_rings(rings: &[Vec<Point3<f32>>]) -> Mesh {
    let n = rings[0].len() as u32;
    let count = rings.len() as u32;
    let vertices = rings.iter().flatten().copied().collect();
    let mut faces = Vec::new();
    for r in 0..count {
        ring_strip(&mut faces, r * n, ((r + 1) % count) * n, n);
    }
    Mesh::new(vertices, faces)
}

/// The solid swept by rotating a profile about the z axis, `segments` times around.
///
/// `profile` lists `[radius, z]` from the bottom pole (radius 0) around the cross-section to
/// the top pole (radius 0), with the solid on the left as it is walked: up the outside of a
/// bottle, then, for a cup, over the rim and down the inside.
pub(super) fn revolve(profile: &[[f32; 2]], segments: u32) -> Mesh {
    let ring = |&[r, z]: &[f32; 2]| -> Vec<Point3<f32>> {
        (0..segments)
            .map(|j| {
                let phi = std::f32::consts::TAU * j as f32 / segments as f32;
                Point3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect()
    };
    let (first, rest) = (profile[0], &profile[1..profile.len() - 1]);
    let last = profile[profile.len() - 1];
    let rings: Vec<_> = rest.iter().map(ring).collect();
    capped_rings(Point3::new(0.0, 0.0, first[1]), &rings, Point3::new(0.0, 0.0, last[1]))
}

/// A tube of elliptic cross-section along a planar `path` whose plane has normal `up`.
/// `half_axes` are the section's half-sizes in the path's plane and along `up`. An open tube is
/// capped flat at both ends; a closed one joins its last ring to its first.
pub(super) fn tube(
    path: &[Point3<f32>],
    closed: bool,
    up: Vector3<f32>,
    half_axes: [f32; 2],
    sides: u32,
) -> Mesh {
    let n = path.len();
    let tangent = |i: usize| -> Vector3<f32> {
        let (prev, next) = if closed {
            (path[(i + n - 1) % n], path[(i + 1) % n])
        } else {
            (path[i.saturating_sub(1)], path[(i + 1).min(n - 1)])
        };
        (next - prev).normalize()
    };
    let rings: Vec<Vec<Point3<f32>>> = (0..n)
        .map(|i| {
            // (in-plane normal, up, tangent) is right-handed, so the ring turns about the tangent.
            let normal = up.cross(&tangent(i));
            (0..sides)
                .map(|k| {
                    let theta = std::f32::consts::TAU * k as f32 / sides as f32;
                    path[i] + normal * (half_axes[0] * theta.cos()) + up * (half_axes[1] * theta.sin())
                })
                .collect()
        })
        .collect();
    if closed { looped_rings(&rings) } else { capped_rings(path[0], &rings, path[n - 1]) }
}

/// A prism of height `height` over a counter-clockwise polygon in the xy plane. The caps are
/// fans from `kernel`, a point from which the whole polygon is visible (L, T and cross outlines
/// all have one), so no general polygon triangulation is needed.
pub(super) fn extrude(polygon: &[[f32; 2]], kernel: [f32; 2], height: f32) -> Mesh {
    let ring = |z: f32| polygon.iter().map(|&[x, y]| Point3::new(x, y, z)).collect::<Vec<_>>();
    capped_rings(
        Point3::new(kernel[0], kernel[1], 0.0),
        &[ring(0.0), ring(height)],
        Point3::new(kernel[0], kernel[1], height),
    )
}

/// `count` points spread evenly over the unit sphere (a Fibonacci lattice): the corner
/// roundings of the rounded box.
pub(super) fn fibonacci_sphere(count: usize) -> Vec<Vector3<f32>> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / count as f32;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f32;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}
