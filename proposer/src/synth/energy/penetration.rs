//! E_pen: the object's surface points inside the hand, by the analytic hand SDF (§A "Hand SDF
//! Calculation").
//!
//! A point inside link L at depth −d pulls the hand as a force ∂(−d)/∂p = ∇d on the point of
//! L where it sits (moving the hand by v moves the point by −v relative to it). The link is
//! needed for that, so each link's primitives are queried on their own; links whose bounding
//! sphere misses the object's, and points outside a link's bounding sphere, are skipped, since
//! neither can be inside.

use nalgebra::{Isometry3, Point3, Vector3, convert};

use crate::error::ProposerError;
use crate::synth::chain::LinkForces;
use crate::synth::hand::SynthHand;
use crate::synth::object::SceneObject;

/// Per-evaluation buffers of the penetration term.
#[derive(Default)]
pub(super) struct Scratch {
    /// Per object point: the smallest distance so far, its gradient and link.
    best: Vec<(f32, Vector3<f32>, usize)>,
    /// Object points that have an entry in `best`.
    touched: Vec<usize>,
    /// The current link's candidate points: indices, positions, distances, gradients.
    index: Vec<usize>,
    points: Vec<Point3<f32>>,
    distance: Vec<f32>,
    gradient: Vec<Vector3<f32>>,
}

/// Σ max(0, −d_hand(x)) over the object's surface points x; forces of `weight·∇d` are added
/// at the penetrating points. `poses` are the hand's link poses.
pub(super) fn penetration(
    hand: &SynthHand,
    object: &SceneObject,
    poses: &[Isometry3<f32>],
    weight: f64,
    forces: &mut LinkForces,
    s: &mut Scratch,
) -> Result<f64, ProposerError> {
    let surface = object.surface_points();
    let (object_center, object_radius) = object.bounding_sphere();
    if s.best.len() != surface.len() {
        s.best = vec![(f32::INFINITY, Vector3::zeros(), 0); surface.len()];
    }
    for shapes in hand.link_shapes() {
        let center = poses[shapes.link] * shapes.center;
        if (center - object_center).norm() > object_radius + shapes.radius {
            continue;
        }
        let r2 = shapes.radius * shapes.radius;
        s.index.clear();
        s.points.clear();
        for (i, x) in surface.iter().enumerate() {
            if (x - center).norm_squared() < r2 {
                s.index.push(i);
                s.points.push(*x);
            }
        }
        if s.index.is_empty() {
            continue;
        }
        s.distance.resize(s.points.len(), 0.0);
        s.gradient.resize(s.points.len(), Vector3::zeros());
        shapes.sdf.distances(poses, &s.points, &mut s.distance, Some(&mut s.gradient))?;
        for ((&i, &d), g) in s.index.iter().zip(&s.distance).zip(&s.gradient) {
            let best = &mut s.best[i];
            if best.0 == f32::INFINITY {
                s.touched.push(i);
            }
            if d < best.0 {
                *best = (d, *g, shapes.link);
            }
        }
    }
    let mut energy = 0.0;
    for &i in &s.touched {
        let (d, g, link) = std::mem::replace(&mut s.best[i], (f32::INFINITY, Vector3::zeros(), 0));
        if d < 0.0 {
            energy -= f64::from(d);
            let g: Vector3<f64> = convert(g);
            forces.add(link, &convert(surface[i]), &(g * weight));
        }
    }
    s.touched.clear();
    Ok(energy)
}
