//! How deep a grasp goes where it must not: into the object, and below the table
//! (UniDexGrasp §C.3.1; the two figures that gate [`q1`](super::q1)).

use nalgebra::{Isometry3, Point3, convert};

use super::MetricError;
use crate::hand::{HandError, HandModel, HandSdf};

/// The object penetration depth: the deepest any of `points` (the object's surface cloud)
/// lies inside the hand whose link poses are `link_poses`, by the hand SDF (m; 0 when none
/// is inside). Points and poses in one frame.
pub fn object_penetration(
    sdf: &HandSdf,
    link_poses: &[Isometry3<f32>],
    points: &[Point3<f32>],
) -> Result<f32, MetricError> {
    if let Some(index) = points.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(MetricError::Invalid { what: "object points", index });
    }
    let mut distances = vec![0.0f32; points.len()];
    sdf.distances(link_poses, points, &mut distances, None)?;
    Ok(distances.iter().fold(0.0f32, |deepest, &d| deepest.max(-d)))
}

/// The table penetration: how far the collision geometry of the hand whose link poses are
/// `link_poses` reaches below the table plane `z = table_height` (m; 0 when it stays above).
///
/// Exact for the primitives themselves (each one's lowest point in closed form), so it
/// agrees with what the simulator and the SDF collide, not with a sampling of the surface.
pub fn table_penetration(
    model: &HandModel,
    link_poses: &[Isometry3<f32>],
    table_height: f32,
) -> Result<f32, MetricError> {
    if link_poses.len() != model.links.len() {
        return Err(HandError::Shape {
            what: "link poses",
            expected: model.links.len(),
            got: link_poses.len(),
        }
        .into());
    }
    let lowest = model
        .links
        .iter()
        .zip(link_poses)
        .flat_map(|(link, pose)| {
            let pose: Isometry3<f64> = convert(*pose);
            link.collision.iter().map(move |p| p.lowest_point(&pose).z as f32)
        })
        .fold(f32::INFINITY, f32::min);
    if lowest.is_nan() {
        return Err(MetricError::Invalid { what: "link poses", index: 0 });
    }
    Ok((table_height - lowest).max(0.0))
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, UnitQuaternion, Vector3};

    use super::*;
    use crate::hand::{Kinematics, Link, Primitive};

    fn one_link(collision: Vec<Primitive>) -> HandModel {
        let link = Link {
            name: "body".into(),
            parent: None,
            origin: Isometry3::identity(),
            joint: None,
            mass: 0.1,
            center_of_mass: Point3::origin(),
            inertia: Matrix3::identity() * 1e-5,
            collision,
        };
        HandModel { name: "one".into(), links: vec![link], joints: vec![] }
    }

    /// The brute-force lowest z of `points` placed by `pose`.
    fn lowest_of(points: impl Iterator<Item = Point3<f64>>, pose: &Isometry3<f64>) -> f64 {
        points.map(|p| (pose * p).z).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn table_penetration_is_the_lowest_point_of_each_primitive() {
        let tilt = Isometry3::from_parts(
            nalgebra::Translation3::new(0.01, -0.02, 0.02),
            UnitQuaternion::from_euler_angles(0.7, -0.4, 0.3),
        );
        let half = Vector3::new(0.01, 0.02, 0.03);
        let (r, h) = (0.015, 0.025);
        // Expected values by brute force over each solid's extreme points: the 8 box
        // corners, and 3600 points on each rim of the cylinder.
        let corners = (0..8).map(|i| {
            let s = |bit: usize| if i >> bit & 1 == 1 { 1.0 } else { -1.0 };
            Point3::new(s(0) * half.x, s(1) * half.y, s(2) * half.z)
        });
        let rims = (0..3600).flat_map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 3600.0;
            [-h, h].map(|z| Point3::new(r * a.cos(), r * a.sin(), z))
        });
        let cases = [
            (Primitive::Cuboid { pose: tilt, half_extents: half }, lowest_of(corners, &tilt)),
            (Primitive::Cylinder { pose: tilt, radius: r, half_length: h }, lowest_of(rims, &tilt)),
            (
                Primitive::Capsule {
                    a: Point3::new(0.0, 0.0, 0.01),
                    b: Point3::new(0.0, 0.03, -0.004),
                    radius: 0.01,
                },
                -0.014,
            ),
            (Primitive::Sphere { center: Point3::new(0.1, 0.0, -0.002), radius: 0.005 }, -0.007),
        ];
        for (primitive, lowest) in cases {
            let model = one_link(vec![primitive.clone()]);
            // The table 1 cm above the primitive's lowest point: 1 cm of penetration.
            let got = table_penetration(&model, &[Isometry3::identity()], lowest as f32 + 0.01).unwrap();
            assert!((got - 0.01).abs() < 2e-6, "{primitive:?}: {got}");
            assert_eq!(
                table_penetration(&model, &[Isometry3::identity()], lowest as f32 - 0.001).unwrap(),
                0.0
            );
        }
    }

    #[test]
    fn the_shadow_hand_palm_reaches_11_mm_below_its_origin() {
        // SPEC: both palm boxes reach half an extent below their centre, 0.038 − 0.049 and
        // 0.014 − 0.025 = −0.011 m in the palm frame; the fingers and thumb start higher.
        // With the palm upright at z = 5 mm the hand is 6 mm into the table.
        let model = HandModel::shadow_hand();
        let mut poses = vec![Isometry3::identity(); model.links.len()];
        let root = Isometry3::translation(0.0, 0.0, 0.005);
        Kinematics::<f32>::new(&model).forward(&root, &vec![0.0; model.dof()], &mut poses).unwrap();
        let depth = table_penetration(&model, &poses, 0.0).unwrap();
        assert!((depth - 0.006).abs() < 1e-6, "{depth}");
        let err = table_penetration(&model, &poses[1..], 0.0);
        assert!(matches!(err, Err(MetricError::Hand(HandError::Shape { .. }))), "{err:?}");
    }

    #[test]
    fn object_penetration_is_the_deepest_point_inside_the_hand() {
        let model = one_link(vec![Primitive::Sphere { center: Point3::origin(), radius: 0.02 }]);
        let sdf = HandSdf::new(&model).unwrap();
        let at = Isometry3::translation(0.0, 0.0, 0.1);
        // Points 3 mm and 1 mm inside the ball, one outside.
        let points =
            [Point3::new(0.017, 0.0, 0.1), Point3::new(0.0, -0.019, 0.1), Point3::new(0.0, 0.0, 0.2)];
        let depth = object_penetration(&sdf, &[at], &points).unwrap();
        assert!((depth - 0.003).abs() < 1e-6, "{depth}");
        assert_eq!(object_penetration(&sdf, &[at], &points[2..]).unwrap(), 0.0);
        let err = object_penetration(&sdf, &[at], &[Point3::new(f32::NAN, 0.0, 0.0)]);
        assert!(matches!(err, Err(MetricError::Invalid { index: 0, .. })), "{err:?}");
    }
}
