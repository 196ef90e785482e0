//! E_hpen: the hand's fingers inside the object, by the object's signed distance.
//!
//! E_pen sees the hand only from the object's surface points, at most a link's radius deep: a
//! finger pushed through a ball has surface points inside it on both sides, whose pulls
//! cancel, and it stays there (without this term a third of the grasps of the bundled balls
//! ended with a finger 2–5 cm inside, `BENCHMARKS.md`, "Grasp synthesis"). Measured from the
//! hand's side the depth is the whole way in, and its gradient points out of the object.

use nalgebra::{Isometry3, Point3};

use crate::synth::chain::LinkForces;
use crate::synth::hand::SynthHand;
use crate::synth::object::SceneObject;

/// Σ over the hand's balls of max(0, radius − φ(centre)), φ the object's signed distance;
/// forces of `weight·(−∇φ)` are added at the centres. `poses` are the hand's link poses.
pub(super) fn hand_penetration(
    hand: &SynthHand,
    object: &SceneObject,
    poses: &[Isometry3<f64>],
    weight: f64,
    forces: &mut LinkForces,
) -> f64 {
    let (bound_center, bound_radius) = object.bounding_sphere();
    let bound_center: Point3<f64> = nalgebra::convert(bound_center);
    let mut energy = 0.0;
    for ball in hand.balls() {
        let center = poses[ball.link] * ball.center;
        // Outside the bounding sphere (of the surface samples) by more than the radius: nothing
        // inside, as far as the samples tell.
        if (center - bound_center).norm() > f64::from(bound_radius) + ball.radius {
            continue;
        }
        let surface = object.signed_distance(&center);
        let depth = ball.radius - surface.distance;
        if depth > 0.0 {
            energy += depth;
            forces.add(ball.link, &center, &(surface.normal * -weight));
        }
    }
    energy
}
