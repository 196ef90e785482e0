//! E_tpen: the hand below the table plane z = 0.
//!
//! Each collision primitive counts by how deep its lowest point is: exact for spheres,
//! capsules, boxes, cylinders and hulls, where a cloud of surface points would only sample it.

use nalgebra::{Isometry3, Vector3};
use unidex_common::hand::HandModel;

use crate::synth::chain::LinkForces;

/// Σ over the primitives of max(0, −z of the lowest point); forces of `weight·∂/∂p` are
/// added at the lowest points.
pub(super) fn table_penetration(
    model: &HandModel,
    poses: &[Isometry3<f64>],
    weight: f64,
    forces: &mut LinkForces,
) -> f64 {
    let mut energy = 0.0;
    for (l, link) in model.links.iter().enumerate() {
        for p in &link.collision {
            let low = p.lowest_point(&poses[l]);
            if low.z < 0.0 {
                energy -= low.z;
                forces.add(l, &low, &(Vector3::z() * -weight));
            }
        }
    }
    energy
}
