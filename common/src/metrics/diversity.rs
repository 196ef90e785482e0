//! How diverse a set of grasps is (UniDexGrasp §C.3.1): the spread of rotations about their
//! chordal L2 mean, of translations and joint angles (conditional: the caller passes the
//! samples drawn for one rotation), and of the hand's keypoints.
//!
//! Every standard deviation here is the population one (divide by N, numpy's default), and
//! a point's spread is its RMS distance to the mean point, the square root of the trace of
//! its covariance.

use faer::Mat;
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

use super::MetricError;

/// The chordal L2 mean of `rotations`, `argmin_R Σᵢ ‖R − Rᵢ‖²_F`: the projection of their
/// arithmetic mean onto SO(3), `U diag(1, 1, det(U Vᵀ)) Vᵀ` for the SVD `U Σ Vᵀ` of `Σᵢ Rᵢ`
/// (the last sign keeps it a rotation rather than a reflection).
pub fn chordal_l2_mean(rotations: &[Rotation3<f64>]) -> Result<Rotation3<f64>, MetricError> {
    check_rotations(rotations)?;
    let sum: Matrix3<f64> = rotations.iter().map(Rotation3::matrix).sum();
    let svd = Mat::from_fn(3, 3, |i, j| sum[(i, j)])
        .svd()
        .map_err(|_| MetricError::Svd { rotations: rotations.len() })?;
    let (u, v) = (svd.U(), svd.V());
    let u = Matrix3::from_fn(|i, j| u[(i, j)]);
    let v = Matrix3::from_fn(|i, j| v[(i, j)]);
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, (u * v.transpose()).determinant().signum()));
    Ok(Rotation3::from_matrix_unchecked(u * flip * v.transpose()))
}

/// The rotation standard deviation: the RMS geodesic angle (radians) between each rotation
/// and their [`chordal_l2_mean`].
pub fn rotation_std(rotations: &[Rotation3<f64>]) -> Result<f64, MetricError> {
    let mean = chordal_l2_mean(rotations)?;
    let sum_sq: f64 = rotations.iter().map(|r| geodesic_angle(&mean, r).powi(2)).sum();
    Ok((sum_sq / rotations.len() as f64).sqrt())
}

/// The angle of the rotation taking `a` to `b`, as `atan2(sin θ, cos θ)` from the
/// antisymmetric part and the trace of `aᵀ b`: accurate near 0 and π alike, where the usual
/// `acos((tr − 1) / 2)` loses half the digits (an error of 1e-8 rad for a perfect match).
fn geodesic_angle(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let m = a.matrix().transpose() * b.matrix();
    // For a rotation by θ, m − mᵀ = 2 sin θ [k]× with ‖[k]×‖_F = √2, and tr m = 1 + 2 cos θ.
    let sin = (m - m.transpose()).norm() / (2.0 * std::f64::consts::SQRT_2);
    let cos = (m.trace() - 1.0) / 2.0;
    sin.atan2(cos)
}

/// The translation standard deviation: the RMS distance (m) of `translations` to their mean.
pub fn translation_std(translations: &[Vector3<f64>]) -> Result<f64, MetricError> {
    let points: Vec<Point3<f64>> = translations.iter().map(|t| Point3::from(*t)).collect();
    point_spread("translations", &points)
}

/// The joint-angle standard deviation: each joint's standard deviation over the samples
/// (radians), averaged over the joints. `samples[i]` holds one grasp's joint angles.
pub fn joint_std<S: AsRef<[f64]>>(samples: &[S]) -> Result<f64, MetricError> {
    let dof = check_rows("joint samples", samples, |v: &f64| v.is_finite())?;
    let n = samples.len() as f64;
    let total: f64 = (0..dof)
        .map(|j| {
            let mean = samples.iter().map(|s| s.as_ref()[j]).sum::<f64>() / n;
            (samples.iter().map(|s| (s.as_ref()[j] - mean).powi(2)).sum::<f64>() / n).sqrt()
        })
        .sum();
    Ok(if dof == 0 { 0.0 } else { total / dof as f64 })
}

/// The keypoint standard deviation: each keypoint's spread over the samples (m), averaged
/// over the keypoints. `samples[i]` holds one grasp's keypoints (the paper uses 15 joint
/// positions of the hand), in one order for all.
pub fn keypoint_std<S: AsRef<[Point3<f64>]>>(samples: &[S]) -> Result<f64, MetricError> {
    let count =
        check_rows("keypoint samples", samples, |p: &Point3<f64>| p.coords.iter().all(|c| c.is_finite()))?;
    let mut total = 0.0;
    let mut column = Vec::with_capacity(samples.len());
    for k in 0..count {
        column.clear();
        column.extend(samples.iter().map(|s| s.as_ref()[k]));
        total += point_spread("keypoint samples", &column)?;
    }
    Ok(if count == 0 { 0.0 } else { total / count as f64 })
}

/// The RMS distance of `points` to their centroid.
fn point_spread(what: &'static str, points: &[Point3<f64>]) -> Result<f64, MetricError> {
    if points.is_empty() {
        return Err(MetricError::Empty { what });
    }
    if let Some(index) = points.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(MetricError::Invalid { what, index });
    }
    let n = points.len() as f64;
    let mean = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    Ok((points.iter().map(|p| (p.coords - mean).norm_squared()).sum::<f64>() / n).sqrt())
}

/// Refuses an empty set of rotations or one with a NaN entry.
fn check_rotations(rotations: &[Rotation3<f64>]) -> Result<(), MetricError> {
    if rotations.is_empty() {
        return Err(MetricError::Empty { what: "rotations" });
    }
    match rotations.iter().position(|r| !r.matrix().iter().all(|v| v.is_finite())) {
        Some(index) => Err(MetricError::Invalid { what: "rotations", index }),
        None => Ok(()),
    }
}

/// The common row length of `samples`, refusing an empty set, rows of differing lengths and
/// entries that fail `valid` (the index reported is the sample's).
fn check_rows<T, S: AsRef<[T]>>(
    what: &'static str,
    samples: &[S],
    valid: impl Fn(&T) -> bool,
) -> Result<usize, MetricError> {
    let first = samples.first().ok_or(MetricError::Empty { what })?.as_ref().len();
    for (index, s) in samples.iter().enumerate() {
        let s = s.as_ref();
        if s.len() != first {
            return Err(MetricError::Length { what, index, expected: first, got: s.len() });
        }
        if !s.iter().all(&valid) {
            return Err(MetricError::Invalid { what, index });
        }
    }
    Ok(first)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Unit, UnitQuaternion};

    use super::*;

    fn about(axis: Vector3<f64>, angle: f64) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle)
    }

    fn chordal_cost(mean: &Rotation3<f64>, rotations: &[Rotation3<f64>]) -> f64 {
        rotations.iter().map(|r| (mean.matrix() - r.matrix()).norm_squared()).sum()
    }

    #[test]
    fn symmetric_spreads_have_their_centre_as_mean_and_their_angle_as_std() {
        // Six rotations, ±α about each axis, all composed after a base rotation: by symmetry
        // the mean is the base, and each sits α from it.
        let base = about(Vector3::new(0.3, -1.0, 0.5), 1.2);
        let alpha = 0.4;
        let rotations: Vec<_> = [Vector3::x(), Vector3::y(), Vector3::z()]
            .into_iter()
            .flat_map(|axis| [base * about(axis, alpha), base * about(axis, -alpha)])
            .collect();
        let mean = chordal_l2_mean(&rotations).unwrap();
        assert!(geodesic_angle(&mean, &base) < 1e-12, "mean {} from the base", geodesic_angle(&mean, &base));
        assert!((rotation_std(&rotations).unwrap() - alpha).abs() < 1e-9);
        // One rotation is its own mean, with no spread.
        assert!(rotation_std(&[base]).unwrap() < 1e-12);
    }

    #[test]
    fn the_geodesic_angle_is_the_rotation_angle() {
        for angle in [0.0, 1e-9, 0.3, 2.0, std::f64::consts::PI - 1e-9] {
            let a = about(Vector3::new(1.0, 2.0, 3.0), 0.7);
            let b = a * about(Vector3::new(-1.0, 0.5, 0.2), angle);
            assert!((geodesic_angle(&a, &b) - angle).abs() < 1e-12, "{angle}: {}", geodesic_angle(&a, &b));
        }
    }

    #[test]
    fn the_chordal_mean_minimises_the_chordal_cost() {
        // An uneven set: the mean must beat every small perturbation of itself.
        let rotations: Vec<_> = (0..7)
            .map(|i| {
                let t = f64::from(i);
                Rotation3::from(UnitQuaternion::from_euler_angles(0.3 * t, 0.5 - 0.2 * t, t * t * 0.05))
            })
            .collect();
        let mean = chordal_l2_mean(&rotations).unwrap();
        assert!((mean.matrix().determinant() - 1.0).abs() < 1e-12, "a rotation, not a reflection");
        let best = chordal_cost(&mean, &rotations);
        for axis in [Vector3::x(), Vector3::y(), Vector3::z(), Vector3::new(1.0, 1.0, -1.0)] {
            for angle in [-1e-3, 1e-3, 0.05] {
                let other = mean * about(axis, angle);
                assert!(chordal_cost(&other, &rotations) > best, "{axis:?} {angle}");
            }
        }
    }

    #[test]
    fn translation_and_joint_std_of_constructed_sets() {
        // The corners of a square of side 2: each √2 from the centre.
        let square =
            [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)].map(|(x, y)| Vector3::new(x, y, 5.0));
        assert!((translation_std(&square).unwrap() - 2f64.sqrt()).abs() < 1e-12);
        // Joint 0 ∈ {0, 2}: std 1; joint 1 ∈ {0, 4}: std 2; their mean 1.5.
        assert!((joint_std(&[vec![0.0, 0.0], vec![2.0, 4.0]]).unwrap() - 1.5).abs() < 1e-12);
        assert_eq!(joint_std(&[[0.3, 0.1]]).unwrap(), 0.0);
    }

    #[test]
    fn keypoint_std_averages_each_keypoints_spread() {
        // Keypoint 0 at ±x (spread 1), keypoint 1 fixed (spread 0): mean 0.5.
        let samples = [
            [Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 2.0, 0.0)],
            [Point3::new(-1.0, 0.0, 0.0), Point3::new(0.0, 2.0, 0.0)],
        ];
        assert!((keypoint_std(&samples).unwrap() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bad_sets_are_refused_with_the_entry_named() {
        assert!(matches!(rotation_std(&[]), Err(MetricError::Empty { what: "rotations" })));
        let nan = Rotation3::from_matrix_unchecked(Matrix3::from_element(f64::NAN));
        assert!(matches!(
            chordal_l2_mean(&[Rotation3::identity(), nan]),
            Err(MetricError::Invalid { index: 1, .. })
        ));
        let ragged = joint_std(&[vec![0.0, 1.0], vec![0.0]]);
        assert!(
            matches!(ragged, Err(MetricError::Length { index: 1, expected: 2, got: 1, .. })),
            "{ragged:?}"
        );
        assert!(matches!(joint_std(&[vec![f64::INFINITY]]), Err(MetricError::Invalid { index: 0, .. })));
        assert!(matches!(translation_std(&[]), Err(MetricError::Empty { .. })));
        let none: [[Point3<f64>; 1]; 0] = [];
        assert!(matches!(keypoint_std(&none), Err(MetricError::Empty { .. })));
    }
}
