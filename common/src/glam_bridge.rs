//! The one place where nalgebra values meet parry/rapier's glam types.
//!
//! unidex does its own geometry in nalgebra; parry 0.31 and rapier 0.36 speak `glamx`
//! (`parry3d::math::{Vector, Pose3}`). Converting here, and nowhere else, keeps the two worlds
//! from leaking into each other.

use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Matrix, Pose3, Rot3, Vector};

/// A nalgebra point as parry's vector type (parry has no separate point type).
#[must_use]
pub fn point_to_glam(p: &Point3<f32>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// A parry vector read back as a nalgebra point.
#[must_use]
pub fn point_from_glam(v: Vector) -> Point3<f32> {
    Point3::new(v.x, v.y, v.z)
}

/// A nalgebra vector as parry's vector type.
#[must_use]
pub fn vector_to_glam(v: &Vector3<f32>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// A parry vector read back as a nalgebra vector.
#[must_use]
pub fn vector_from_glam(v: Vector) -> Vector3<f32> {
    Vector3::new(v.x, v.y, v.z)
}

/// A nalgebra rigid transform as parry/rapier's pose.
#[must_use]
pub fn isometry_to_pose(iso: &Isometry3<f32>) -> Pose3 {
    let q = iso.rotation.quaternion();
    Pose3::from_parts(vector_to_glam(&iso.translation.vector), Rot3::from_xyzw(q.i, q.j, q.k, q.w))
}

/// A parry/rapier pose read back as a nalgebra rigid transform.
#[must_use]
pub fn isometry_from_pose(pose: &Pose3) -> Isometry3<f32> {
    let r = pose.rotation;
    Isometry3::from_parts(
        Translation3::from(vector_from_glam(pose.translation)),
        UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// A nalgebra 3×3 matrix (an inertia tensor, say) as parry's matrix type.
#[must_use]
pub fn matrix_to_glam(m: &Matrix3<f32>) -> Matrix {
    Matrix::from_cols(
        vector_to_glam(&m.column(0).into_owned()),
        vector_to_glam(&m.column(1).into_owned()),
        vector_to_glam(&m.column(2).into_owned()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        let p = Point3::new(1.0, -2.0, 3.5);
        assert_eq!(point_from_glam(point_to_glam(&p)), p);
        let v = Vector3::new(0.25, 4.0, -1.0);
        assert_eq!(vector_from_glam(vector_to_glam(&v)), v);
        let iso = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.4, -0.5, 0.6));
        let back = isometry_from_pose(&isometry_to_pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        // The pose must act on points exactly as the isometry does.
        let moved = isometry_to_pose(&iso) * point_to_glam(&p);
        assert!((point_from_glam(moved) - iso * p).norm() < 1e-5);
        // Matrices must act on vectors alike (columns, not rows).
        let m = Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0);
        assert_eq!(vector_from_glam(matrix_to_glam(&m) * vector_to_glam(&v)), m * v);
    }
}
