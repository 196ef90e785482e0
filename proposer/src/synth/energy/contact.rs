//! E_dis and E_fc, the two terms of the contacts: both read each contact's projection onto
//! the object, so they are evaluated together.

use nalgebra::{Point3, Vector3};

use crate::synth::object::{ContactNormal, SceneObject};

/// E_dis and E_fc of world contact points `contacts`; `grads[i]` receives
/// `w_dis·∂E_dis/∂xᵢ + w_fc·∂E_fc/∂xᵢ`, `normals` is scratch. Returns `(E_dis, E_fc)`.
pub(super) fn contact_terms(
    object: &SceneObject,
    contacts: &[Point3<f64>],
    normals: &mut Vec<ContactNormal>,
    grads: &mut Vec<Vector3<f64>>,
    w_dis: f64,
    w_fc: f64,
) -> (f64, f64) {
    normals.clear();
    grads.clear();
    let mut dis = 0.0;
    for x in contacts {
        let (s, shading) = object.contact(x);
        dis += s.distance.abs();
        normals.push(shading);
        // d|φ|/dx = sign(φ)·∇φ, and ∇φ is the unit normal.
        grads.push(s.normal * (w_dis * s.distance.signum()));
    }
    let fc = force_closure(contacts, normals, &object.center(), |i, g| grads[i] += g * w_fc);
    (dis, fc)
}

/// E_fc = ‖n·G‖² for contacts `points` with unit normals `normals` (DexGraspNet): G stacks
/// [I₃ ; [xᵢ]×], so n·G is the net wrench of the normals, (F, τ) = (Σ nᵢ, Σ nᵢ × rᵢ) with
/// rᵢ = xᵢ − `center`. `grad(i, g)` is called with g = ∂E_fc/∂xᵢ: 2·τ × nᵢ through the lever,
/// plus Jᵢᵀ·2(F + rᵢ × τ) through the normal turning as the contact slides (Jᵢ = ∂nᵢ/∂xᵢ).
pub(super) fn force_closure(
    points: &[Point3<f64>],
    normals: &[ContactNormal],
    center: &Point3<f64>,
    mut grad: impl FnMut(usize, Vector3<f64>),
) -> f64 {
    let mut force = Vector3::zeros();
    let mut torque = Vector3::zeros();
    for (x, n) in points.iter().zip(normals) {
        force += n.normal;
        torque += n.normal.cross(&(x - center));
    }
    for (i, (x, n)) in points.iter().zip(normals).enumerate() {
        let d_normal = (force + (x - center).cross(&torque)) * 2.0;
        grad(i, torque.cross(&n.normal) * 2.0 + n.jacobian.transpose() * d_normal);
    }
    force.norm_squared() + torque.norm_squared()
}

#[cfg(test)]
mod tests {
    use nalgebra::Matrix3;

    use super::*;

    /// The normal field of a ball about `c`, with its exact Jacobian (I − nnᵀ)/r.
    fn radial(c: &Point3<f64>, x: &Point3<f64>) -> ContactNormal {
        let r = x - c;
        let n = r.normalize();
        ContactNormal { normal: n, jacobian: (Matrix3::identity() - n * n.transpose()) / r.norm() }
    }

    /// Fixed normals: the gradient through the lever alone.
    fn fixed(n: Vector3<f64>) -> ContactNormal {
        ContactNormal { normal: n.normalize(), jacobian: Matrix3::zeros() }
    }

    /// Checks `grad` against central differences of E_fc with the normals `field` gives.
    fn check(pts: &[Point3<f64>], c: &Point3<f64>, field: impl Fn(usize, &Point3<f64>) -> ContactNormal) {
        let normals: Vec<_> = pts.iter().enumerate().map(|(i, p)| field(i, p)).collect();
        let mut grads = vec![Vector3::zeros(); pts.len()];
        force_closure(pts, &normals, c, |i, g| grads[i] = g);
        let eps = 1e-6;
        for i in 0..pts.len() {
            for k in 0..3 {
                let at = |d: f64| {
                    let mut p = pts.to_vec();
                    p[i][k] += d;
                    let normals: Vec<_> = p.iter().enumerate().map(|(j, q)| field(j, q)).collect();
                    force_closure(&p, &normals, c, |_, _| {})
                };
                let numeric = (at(eps) - at(-eps)) / (2.0 * eps);
                assert!((numeric - grads[i][k]).abs() < 1e-6, "{i},{k}: {numeric} vs {}", grads[i][k]);
            }
        }
    }

    /// Four normals pointing at a common centre from opposite sides close the wrench; the
    /// gradient matches central differences, at fixed normals and through a ball's turning
    /// normals (whose net force has no other gradient: a ball's normals exert no torque).
    #[test]
    fn force_closure_is_zero_for_antipodal_pairs_and_its_gradient_is_right() {
        let c = Point3::new(0.1, 0.2, 0.3);
        let pts: Vec<_> =
            [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()].iter().map(|d| c + d * 0.05).collect();
        let normals: Vec<_> = pts.iter().map(|p| radial(&c, p)).collect();
        assert!(force_closure(&pts, &normals, &c, |_, _| {}) < 1e-24);

        let pts =
            vec![Point3::new(0.13, 0.21, 0.29), Point3::new(0.08, 0.24, 0.33), Point3::new(0.11, 0.17, 0.31)];
        let normals =
            [Vector3::new(1.0, 0.2, -0.1), Vector3::new(-0.3, 1.0, 0.4), Vector3::new(0.1, -0.5, 1.0)];
        check(&pts, &c, |i, _| fixed(normals[i]));
        check(&pts, &c, |_, x| radial(&c, x));
        // On a ball the normals pass through the centre and exert no torque: held fixed they
        // give no gradient, turning they do.
        let on_ball: Vec<_> = pts.iter().map(|p| c + (p - c).normalize() * 0.05).collect();
        let norm = |field: &dyn Fn(&Point3<f64>) -> ContactNormal| {
            let normals: Vec<_> = on_ball.iter().map(field).collect();
            let mut total = 0.0;
            force_closure(&on_ball, &normals, &c, |_, g| total += g.norm());
            total
        };
        assert!(norm(&|p| fixed(p - c)) < 1e-9);
        assert!(norm(&|p| radial(&c, p)) > 1.0);
        check(&on_ball, &c, |_, x| radial(&c, x));
    }
}
