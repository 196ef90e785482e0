//! E_dis and E_fc, the two terms of the contacts: both read each contact's projection onto
//! the object, so they are evaluated together.

use nalgebra::{Point3, Vector3};

use crate::object::SceneObject;

/// E_dis and E_fc of world contact points `contacts`; `grads[i]` receives
/// `w_dis·∂E_dis/∂xᵢ + w_fc·∂E_fc/∂xᵢ`, `normals` is scratch. Returns `(E_dis, E_fc)`.
pub(super) fn contact_terms(
    object: &SceneObject,
    contacts: &[Point3<f64>],
    normals: &mut Vec<Vector3<f64>>,
    grads: &mut Vec<Vector3<f64>>,
    w_dis: f64,
    w_fc: f64,
) -> (f64, f64) {
    normals.clear();
    grads.clear();
    let mut dis = 0.0;
    for x in contacts {
        let s = object.signed_distance(x);
        dis += s.distance.abs();
        normals.push(s.normal);
        // d|φ|/dx = sign(φ)·∇φ, and ∇φ is the unit normal.
        grads.push(s.normal * (w_dis * s.distance.signum()));
    }
    let fc = force_closure(contacts, normals, &object.center(), |i, g| grads[i] += g * w_fc);
    (dis, fc)
}

/// E_fc = ‖n·G‖² for contacts `points` with unit normals `normals` (DexGraspNet): G stacks
/// [I₃ ; [xᵢ]×], so n·G is the net wrench of the normals, (Σ nᵢ, Σ nᵢ × rᵢ) with
/// rᵢ = xᵢ − `center`. `grad(i, g)` is called with g = ∂E_fc/∂xᵢ at fixed normals:
/// 2·τ × nᵢ, τ the net torque.
pub(super) fn force_closure(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    center: &Point3<f64>,
    mut grad: impl FnMut(usize, Vector3<f64>),
) -> f64 {
    let mut force = Vector3::zeros();
    let mut torque = Vector3::zeros();
    for (x, n) in points.iter().zip(normals) {
        force += n;
        torque += n.cross(&(x - center));
    }
    for (i, n) in normals.iter().enumerate() {
        grad(i, torque.cross(n) * 2.0);
    }
    force.norm_squared() + torque.norm_squared()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four normals pointing at a common centre from opposite sides close the wrench; the
    /// gradient at fixed normals matches central differences.
    #[test]
    fn force_closure_is_zero_for_antipodal_pairs_and_its_gradient_is_right() {
        let c = Point3::new(0.1, 0.2, 0.3);
        let pts: Vec<_> =
            [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()].iter().map(|d| c + d * 0.05).collect();
        let normals: Vec<_> = pts.iter().map(|p| (p - c).normalize()).collect();
        assert!(force_closure(&pts, &normals, &c, |_, _| {}) < 1e-24);

        let pts: Vec<Point3<f64>> =
            vec![Point3::new(0.13, 0.21, 0.29), Point3::new(0.08, 0.24, 0.33), Point3::new(0.11, 0.17, 0.31)];
        let normals: Vec<Vector3<f64>> = vec![
            Vector3::new(1.0, 0.2, -0.1).normalize(),
            Vector3::new(-0.3, 1.0, 0.4).normalize(),
            Vector3::new(0.1, -0.5, 1.0).normalize(),
        ];
        let mut grads = [Vector3::zeros(); 3];
        force_closure(&pts, &normals, &c, |i, g| grads[i] = g);
        let eps = 1e-6;
        for i in 0..3 {
            for k in 0..3 {
                let at = |d: f64| {
                    let mut p = pts.clone();
                    p[i][k] += d;
                    force_closure(&p, &normals, &c, |_, _| {})
                };
                let numeric = (at(eps) - at(-eps)) / (2.0 * eps);
                assert!((numeric - grads[i][k]).abs() < 1e-8, "{i},{k}: {numeric} vs {}", grads[i][k]);
            }
        }
    }
}
