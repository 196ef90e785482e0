//! The contacts of a hand pose, for [`q1`](super::q1) (UniDexGrasp §C.3.1): every link that
//! comes within the contact distance of the object's point cloud touches it once, at the
//! cloud point nearest to the link, pushing along the object's inward normal there.
//!
//! One contact per link (the link's nearest point) rather than one per close point keeps a
//! finger lying along the surface from counting as many fingers.

use nalgebra::{Isometry3, Unit};

use super::{Contact, MetricError, Q1Params};
use crate::hand::{HandError, HandModel, HandSdf};
use crate::objects::PointCloud;

/// Finds which links of a hand touch an object: the hand's collision primitives, one signed
/// distance per link.
#[derive(Clone, Debug)]
pub struct ContactFinder {
    /// One SDF per link that has collision geometry, each holding that link's primitives
    /// only, so that its distance is the distance to that link.
    links: Vec<HandSdf>,
}

impl ContactFinder {
    /// Prepares the links of `model` that have collision geometry.
    pub fn new(model: &HandModel) -> Result<Self, HandError> {
        let mut links = Vec::new();
        for (l, link) in model.links.iter().enumerate() {
            if link.collision.is_empty() {
                continue;
            }
            // The same model with every other link's geometry removed: link indices, and
            // so the link poses of forward kinematics, stay valid.
            let mut only = model.clone();
            for (i, other) in only.links.iter_mut().enumerate() {
                if i != l {
                    other.collision.clear();
                }
            }
            links.push(HandSdf::new(&only)?);
        }
        Ok(Self { links })
    }

    /// Number of links that can make contact (those with collision geometry).
    #[must_use]
    pub fn link_count(&self) -> usize {
        self.links.len()
    }

    /// The contacts of the hand whose link poses are `link_poses` (from
    /// [`crate::hand::Kinematics::forward`]) with the object sampled by `cloud` (outward
    /// normals), both in one frame: the contacts come back in it. A link counts when the
    /// cloud comes within `params.contact_distance` of it (or into it).
    pub fn contacts(
        &self,
        link_poses: &[Isometry3<f32>],
        cloud: &PointCloud,
        params: &Q1Params,
    ) -> Result<Vec<Contact>, MetricError> {
        if cloud.points.is_empty() {
            return Err(MetricError::Empty { what: "object cloud" });
        }
        if cloud.normals.len() != cloud.points.len() {
            return Err(MetricError::Length {
                what: "object cloud normals",
                index: 0,
                expected: cloud.points.len(),
                got: cloud.normals.len(),
            });
        }
        if let Some(index) = cloud.points.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
            return Err(MetricError::Invalid { what: "object cloud points", index });
        }
        let reach = params.contact_distance as f32;
        let mut distances = vec![0.0f32; cloud.points.len()];
        let mut contacts = Vec::new();
        for link in &self.links {
            link.distances(link_poses, &cloud.points, &mut distances, None)?;
            let (nearest, &d) = distances
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))
                .expect("the cloud is not empty");
            if d >= reach {
                continue;
            }
            let inward = -cloud.normals[nearest].cast::<f64>();
            let normal = Unit::try_new(inward, 1e-12)
                .filter(|n| n.iter().all(|v| v.is_finite()))
                .ok_or(MetricError::Invalid { what: "object cloud normals", index: nearest })?;
            contacts.push(Contact { point: cloud.points[nearest].cast::<f64>(), normal });
        }
        Ok(contacts)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Point3, Vector3};

    use super::*;
    use crate::hand::{Kinematics, Link, Primitive};
    use crate::metrics::{Penetration, q1};

    /// Radius of the ball the tests grasp (m).
    const BALL: f64 = 0.04;
    /// Radius of the spherical "fingertips" of the test hand (m).
    const TIP: f64 = 0.01;

    fn link(name: &str, parent: Option<usize>, at: Vector3<f64>, collision: Vec<Primitive>) -> Link {
        Link {
            name: name.into(),
            parent,
            origin: Isometry3::translation(at.x, at.y, at.z),
            joint: None,
            mass: 0.01,
            center_of_mass: Point3::origin(),
            inertia: Matrix3::identity() * 1e-6,
            collision,
        }
    }

    /// A palm without geometry and four ball fingertips fixed to it, their surfaces `gaps`
    /// (m) from the ball of radius [`BALL`]: three 120° apart on the equator, one above.
    fn hand(gaps: [f64; 4]) -> HandModel {
        let tip = || vec![Primitive::Sphere { center: Point3::origin(), radius: TIP }];
        let mut links = vec![link("palm", None, Vector3::zeros(), vec![])];
        for (k, gap) in gaps.iter().enumerate() {
            let dir = if k < 3 {
                let phi = std::f64::consts::TAU * k as f64 / 3.0;
                Vector3::new(phi.cos(), phi.sin(), 0.0)
            } else {
                Vector3::z()
            };
            links.push(link(&format!("tip{k}"), Some(0), dir * (BALL + TIP + gap), tip()));
        }
        HandModel { name: "tips".into(), links, joints: vec![] }
    }

    /// The ball sampled by a Fibonacci lattice, with exact outward normals.
    fn ball_cloud(count: usize) -> PointCloud {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let normals: Vec<Vector3<f32>> = (0..count)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                Vector3::new(r * phi.cos(), r * phi.sin(), z).cast::<f32>()
            })
            .collect();
        let points = normals.iter().map(|n| Point3::from(n * BALL as f32)).collect();
        PointCloud { points, normals }
    }

    fn poses(model: &HandModel) -> Vec<Isometry3<f32>> {
        let mut out = vec![Isometry3::identity(); model.links.len()];
        Kinematics::<f32>::new(model).forward(&Isometry3::identity(), &[], &mut out).unwrap();
        out
    }

    #[test]
    fn links_within_the_contact_distance_touch_at_the_nearest_point() {
        // Tips 4 mm off the ball count, the fourth, 2 cm off, does not.
        let model = hand([0.004, 0.004, 0.004, 0.02]);
        let finder = ContactFinder::new(&model).unwrap();
        assert_eq!(finder.link_count(), 4, "the palm has no geometry");
        let cloud = ball_cloud(4000);
        let contacts = finder.contacts(&poses(&model), &cloud, &Q1Params::default()).unwrap();
        assert_eq!(contacts.len(), 3);
        // Lattice spacing on the ball: sqrt(4π R² / 4000) ≈ 2.2 mm, so the nearest cloud point
        // is within that of the exact contact, and its normal within that angle of radial.
        let spacing = (4.0 * std::f64::consts::PI / 4000.0).sqrt() * BALL;
        for (k, c) in contacts.iter().enumerate() {
            let phi = std::f64::consts::TAU * k as f64 / 3.0;
            let dir = Vector3::new(phi.cos(), phi.sin(), 0.0);
            assert!((c.point.coords - dir * BALL).norm() < spacing, "tip {k} at {}", c.point);
            assert!(
                c.normal.dot(&-dir) > (spacing / BALL).cos() - 1e-6,
                "tip {k} pushes along {}",
                *c.normal
            );
        }
        // The same grasp as the exact three-contact layout, up to the sampling.
        let exact: Vec<Contact> = (0..3)
            .map(|k| {
                let phi = std::f64::consts::TAU * f64::from(k) / 3.0;
                let out = Vector3::new(phi.cos(), phi.sin(), 0.0);
                Contact { point: Point3::from(out * BALL), normal: Unit::new_normalize(-out) }
            })
            .collect();
        let params = Q1Params::default();
        let of = |c: &[Contact]| q1(c, &Point3::origin(), &Penetration::default(), &params).unwrap();
        let (sampled, analytic) = (of(&contacts), of(&exact));
        assert!((sampled - analytic).abs() < 0.1 * analytic, "sampled {sampled}, exact {analytic}");
    }

    #[test]
    fn a_hand_in_the_object_still_touches_it_and_bad_clouds_are_refused() {
        // A tip sunk 3 mm into the ball is a contact; the others are far away.
        let model = hand([-0.003, 0.05, 0.05, 0.05]);
        let finder = ContactFinder::new(&model).unwrap();
        let mut cloud = ball_cloud(2000);
        let poses = poses(&model);
        assert_eq!(finder.contacts(&poses, &cloud, &Q1Params::default()).unwrap().len(), 1);

        cloud.normals.pop();
        let err = finder.contacts(&poses, &cloud, &Q1Params::default());
        assert!(matches!(err, Err(MetricError::Length { expected: 2000, got: 1999, .. })), "{err:?}");
        cloud.normals.push(Vector3::x());
        cloud.points[7].x = f32::NAN;
        let err = finder.contacts(&poses, &cloud, &Q1Params::default());
        assert!(matches!(err, Err(MetricError::Invalid { index: 7, .. })), "{err:?}");
        let err = finder.contacts(&poses[..2], &ball_cloud(10), &Q1Params::default());
        assert!(matches!(err, Err(MetricError::Hand(HandError::Shape { .. }))), "{err:?}");
    }
}
