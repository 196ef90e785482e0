//! Contacts read back from the last physics step: contact forces from the impulses rapier
//! applied and which bodies touch; actuator efforts by `hand.rs` with [`impulse_to_force`].

use crate::glam_bridge::vector_from_glam;
use nalgebra::Vector3;
use rapier3d::prelude::{PhysicsWorld, RigidBodyHandle};

/// Joint and friction impulses are kept per solver iteration (rapier's substep): this turns
/// one into the mean force over the physics step.
pub(crate) fn impulse_to_force(world: &PhysicsWorld) -> f32 {
    let p = &world.integration_parameters;
    p.num_solver_iterations as f32 / p.dt
}

/// Net contact force (N, world frame) on `body`, from every contact of every collider it has.
pub(crate) fn contact_force(world: &PhysicsWorld, body: RigidBodyHandle) -> Vector3<f32> {
    // Normal impulses are summed over the step's solver iterations; the world-frame friction
    // impulse is the last iteration's alone.
    let (normal_to_force, friction_to_force) =
        (1.0 / world.integration_parameters.dt, impulse_to_force(world));
    let mut force = Vector3::zeros();
    let Some(rb) = world.bodies.get(body) else {
        return force;
    };
    for &collider in rb.colliders() {
        for pair in world.narrow_phase.contact_pairs_with(collider) {
            // rapier's normal points from the first collider to the second; the contact pushes
            // the first collider back along it and the second forward.
            let sign = if pair.collider1 == collider { -1.0 } else { 1.0 };
            for manifold in pair.solver_manifolds() {
                let normal = vector_from_glam(manifold.data.normal);
                for point in &manifold.points {
                    let friction = vector_from_glam(point.data.warmstart_tangent_world);
                    force +=
                        (normal * point.data.impulse * normal_to_force - friction * friction_to_force) * sign;
                }
            }
        }
    }
    force
}

/// Which of `bodies` have a contact point with one of `body`'s colliders within `within` (m;
/// penetration counts) after the last physics step: `out[i]` for `bodies[i]`.
pub(crate) fn touching(
    world: &PhysicsWorld,
    body: RigidBodyHandle,
    bodies: &[RigidBodyHandle],
    within: f32,
    out: &mut [bool],
) {
    out.fill(false);
    let Some(rb) = world.bodies.get(body) else {
        return;
    };
    for &collider in rb.colliders() {
        for pair in world.narrow_phase.contact_pairs_with(collider) {
            let other = if pair.collider1 == collider { pair.collider2 } else { pair.collider1 };
            let Some(parent) = world.colliders.get(other).and_then(|c| c.parent()) else { continue };
            let Some(i) = bodies.iter().position(|&b| b == parent) else { continue };
            if !out[i] {
                out[i] = pair.manifolds().iter().any(|m| m.points.iter().any(|p| p.dist <= within));
            }
        }
    }
}
