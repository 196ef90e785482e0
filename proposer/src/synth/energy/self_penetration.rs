//! E_spen: keypoints on the hand's capsule axes that come closer than a finger's thickness
//! (DexGraspNet, after [25] of the reference).

use nalgebra::{Point3, Vector3};

/// Keypoints closer than this are penetrating each other (m). DexGraspNet's 0.02.
pub const SELF_PENETRATION_DISTANCE: f64 = 0.02;

/// Below this distance two keypoints count as the same point (m), which DexGraspNet skips
/// rather than push apart in no direction.
const SAME_POINT: f64 = 1e-6;

/// Σ_{i≠j} max(0, D − ‖pᵢ − pⱼ‖) over ordered pairs (each pair twice, as written in eq. 1's
/// reference); `grads[i]` receives `weight·∂E_spen/∂pᵢ`.
pub(super) fn self_penetration(points: &[Point3<f64>], grads: &mut Vec<Vector3<f64>>, weight: f64) -> f64 {
    grads.clear();
    grads.resize(points.len(), Vector3::zeros());
    let mut energy = 0.0;
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            let offset = points[i] - points[j];
            let d = offset.norm();
            if !(SAME_POINT..SELF_PENETRATION_DISTANCE).contains(&d) {
                continue;
            }
            energy += 2.0 * (SELF_PENETRATION_DISTANCE - d);
            let push = offset * (2.0 * weight / d);
            grads[i] -= push;
            grads[j] += push;
        }
    }
    energy
}
