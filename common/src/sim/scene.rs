//! The static part of the scene and the object: a table top at z = 0 and one rigid body made
//! of the object's convex pieces.

use crate::glam_bridge::point_to_glam;
use crate::objects::Mesh;
use rapier3d::prelude::{
    ColliderBuilder, ColliderSet, RigidBodyBuilder, RigidBodyHandle, RigidBodySet, SharedShape, Vector,
};

use super::contacts;
use super::error::SimError;
use super::hull::Hull;
use super::params::SimParams;

/// Adds the table: a fixed half-space whose surface is the plane z = 0 (the reference's
/// tabletop plane), so nothing falls off an edge and the contact test is the cheapest there is.
pub(crate) fn add_table(bodies: &mut RigidBodySet, colliders: &mut ColliderSet, params: &SimParams) {
    let table = bodies.insert(RigidBodyBuilder::fixed());
    let top = ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
        .friction(params.table_friction)
        .collision_groups(contacts::table());
    colliders.insert_with_parent(top, table, bodies);
}

/// Adds the object at the origin: one dynamic body, one convex-hull collider per piece (object
/// frame, metres), mass and inertia from `params.object_density`.
pub(crate) fn add_object(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    pieces: &[Mesh],
    params: &SimParams,
) -> Result<RigidBodyHandle, SimError> {
    if pieces.is_empty() {
        return Err(SimError::NoPieces);
    }
    // Build every collider before touching the sets, so a bad piece leaves them unchanged.
    let shapes = pieces
        .iter()
        .enumerate()
        .map(|(piece, mesh)| {
            let degenerate = || SimError::DegeneratePiece { piece, vertices: mesh.vertices.len() };
            if mesh.vertices.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
                return Err(degenerate());
            }
            let points: Vec<Vector> = mesh.vertices.iter().map(point_to_glam).collect();
            Hull::collider(&points).ok_or_else(degenerate)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let volume: f32 = shapes.iter().map(|s| s.shape.mass_properties(1.0).mass()).sum();
    if !(volume.is_finite() && volume > 0.0) {
        return Err(SimError::Massless { volume });
    }
    // Sleeping is off everywhere: a world is short-lived and always has a moving hand, and
    // an object that never sleeps behaves the same in every episode.
    let body = bodies.insert(RigidBodyBuilder::dynamic().can_sleep(false));
    for shape in shapes {
        let collider = shape
            .density(params.object_density)
            .friction(params.object_friction)
            .collision_groups(contacts::object());
        colliders.insert_with_parent(collider, body, bodies);
    }
    Ok(body)
}
