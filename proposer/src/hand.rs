//! The hand as grasp synthesis sees it: its kinematic chain, the contact candidates, the
//! self-penetration keypoints, its collision primitives split per link, and its fingers as
//! chains of balls.

use nalgebra::{Isometry3, Point3, convert};
use unidex_common::hand::{HandModel, HandPoints, HandSdf, LinkPoint, Primitive};

use crate::chain::HandChain;
use crate::coupling::Coupling;
use crate::error::ProposerError;

/// A hand prepared for the synthesis energy.
#[derive(Clone, Debug)]
pub struct SynthHand {
    model: HandModel,
    chain: HandChain,
    coupling: Coupling,
    contact_pool: Vec<LinkPoint>,
    keypoints: Vec<LinkPoint>,
    link_shapes: Vec<LinkShapes>,
    balls: Vec<LinkBall>,
}

/// A ball fixed to a link: the hand's spheres and capsules are unions of such balls (a
/// capsule is the set of balls centred on its segment), sampled along each segment at most one
/// radius apart, so the union of the samples dips under the capsule's surface by at most
/// 13 % of its radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LinkBall {
    /// Index of the link.
    pub link: usize,
    /// Centre in the link frame (m).
    pub center: Point3<f64>,
    /// Radius (m).
    pub radius: f64,
}

/// One link's collision primitives: their own signed distance, so a penetrating object point
/// can be traced to the link it is in (the whole-hand [`HandSdf`] gives only the distance),
/// and a bounding sphere that lets the penetration energy skip links and points cheaply.
#[derive(Clone, Debug)]
pub(crate) struct LinkShapes {
    /// Index of the link.
    pub link: usize,
    /// The link's primitives alone.
    pub sdf: HandSdf,
    /// Bounding sphere of the primitives, in the link frame (m).
    pub center: Point3<f32>,
    /// Its radius (m).
    pub radius: f32,
}

impl SynthHand {
    /// Prepares `model` with its `points`. Contacts are drawn from the contact candidates and
    /// the fingertips together (DexGraspNet's ~140 points on the palmar side).
    pub fn new(model: HandModel, points: &HandPoints) -> Result<Self, ProposerError> {
        let contact_pool: Vec<LinkPoint> =
            points.contact_candidates.iter().chain(&points.fingertips).copied().collect();
        if contact_pool.is_empty() {
            return Err(ProposerError::NoContactCandidates { hand: model.name.clone() });
        }
        let mut link_shapes = Vec::new();
        for (link, l) in model.links.iter().enumerate().filter(|(_, l)| !l.collision.is_empty()) {
            let mut alone = model.clone();
            for (other, ol) in alone.links.iter_mut().enumerate() {
                if other != link {
                    ol.collision.clear();
                }
            }
            let (center, radius) = bounding_sphere(&l.collision);
            link_shapes.push(LinkShapes {
                link,
                sdf: HandSdf::new(&alone)?,
                center: convert(center),
                radius: radius as f32,
            });
        }
        let balls = model
            .links
            .iter()
            .enumerate()
            .flat_map(|(link, l)| l.collision.iter().flat_map(move |p| primitive_balls(link, p)))
            .collect();
        Ok(Self {
            chain: HandChain::new(&model),
            coupling: Coupling::new(&model)?,
            contact_pool,
            keypoints: points.keypoints.clone(),
            link_shapes,
            balls,
            model,
        })
    }

    /// The bundled ShadowHand with its bundled points.
    pub fn shadow_hand() -> Result<Self, ProposerError> {
        let model = HandModel::shadow_hand();
        let points = HandPoints::shadow_hand(&model)?;
        Self::new(model, &points)
    }

    /// The hand model.
    #[must_use]
    pub fn model(&self) -> &HandModel {
        &self.model
    }

    /// Its kinematic chain.
    #[must_use]
    pub fn chain(&self) -> &HandChain {
        &self.chain
    }

    /// Its joint couplings (J0 follows J1), which every synthesised grasp satisfies.
    #[must_use]
    pub fn coupling(&self) -> &Coupling {
        &self.coupling
    }

    /// The points contacts are drawn from: contact candidates, then fingertips.
    #[must_use]
    pub fn contact_pool(&self) -> &[LinkPoint] {
        &self.contact_pool
    }

    /// The self-penetration keypoints.
    #[must_use]
    pub fn keypoints(&self) -> &[LinkPoint] {
        &self.keypoints
    }

    pub(crate) fn link_shapes(&self) -> &[LinkShapes] {
        &self.link_shapes
    }

    /// The balls of the hand's spheres and capsules: the fingers and the thumb, where a hand
    /// can thread an object. Boxes, cylinders and hulls (the ShadowHand's palm) have none.
    pub(crate) fn balls(&self) -> &[LinkBall] {
        &self.balls
    }
}

/// The balls whose union is (a sampling of) primitive `p` of `link`; none for primitives
/// other than spheres and capsules.
fn primitive_balls(link: usize, p: &Primitive) -> Vec<LinkBall> {
    match *p {
        Primitive::Sphere { center, radius } => vec![LinkBall { link, center, radius }],
        Primitive::Capsule { a, b, radius } => {
            let intervals = ((b - a).norm() / radius).ceil().max(1.0) as usize;
            (0..=intervals)
                .map(|i| LinkBall { link, center: a + (b - a) * (i as f64 / intervals as f64), radius })
                .collect()
        }
        Primitive::Cuboid { .. } | Primitive::Cylinder { .. } | Primitive::ConvexHull { .. } => Vec::new(),
    }
}

/// A sphere around all of `primitives` (link frame): the mean of their own bounding spheres'
/// centres, grown to enclose each.
fn bounding_sphere(primitives: &[Primitive]) -> (Point3<f64>, f64) {
    let spheres: Vec<(Point3<f64>, f64)> = primitives.iter().map(primitive_sphere).collect();
    let center = Point3::from(
        spheres.iter().map(|(c, _)| c.coords).sum::<nalgebra::Vector3<f64>>() / spheres.len() as f64,
    );
    let radius = spheres.iter().map(|(c, r)| (c - center).norm() + r).fold(0.0, f64::max);
    (center, radius)
}

fn primitive_sphere(p: &Primitive) -> (Point3<f64>, f64) {
    match p {
        Primitive::Sphere { center, radius } => (*center, *radius),
        Primitive::Capsule { a, b, radius } => (nalgebra::center(a, b), (b - a).norm() / 2.0 + radius),
        Primitive::Cuboid { pose, half_extents } => {
            (Point3::from(pose.translation.vector), half_extents.norm())
        }
        Primitive::Cylinder { pose, radius, half_length } => {
            (Point3::from(pose.translation.vector), radius.hypot(*half_length))
        }
        Primitive::ConvexHull { points } => {
            let c = Point3::from(
                points.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / points.len().max(1) as f64,
            );
            (c, points.iter().map(|p| (p - c).norm()).fold(0.0, f64::max))
        }
    }
}

/// The point of primitive `p` (of a link at world pose `pose`) with the lowest world z.
///
/// The lowest point of a rigid convex body moves, to first order, like the body point that is
/// lowest now (the envelope theorem), so the table energy's gradient treats it as a point
/// fixed to the link.
pub(crate) fn lowest_point(p: &Primitive, pose: &Isometry3<f64>) -> Point3<f64> {
    let down = -nalgebra::Vector3::z();
    match p {
        Primitive::Sphere { center, radius } => pose * center + down * *radius,
        Primitive::Capsule { a, b, radius } => {
            let (a, b) = (pose * a, pose * b);
            (if a.z <= b.z { a } else { b }) + down * *radius
        }
        Primitive::Cuboid { pose: local, half_extents } => {
            let world = pose * local;
            let axes = world.rotation.to_rotation_matrix();
            // Along each box axis, the half that points down.
            let offset = (0..3)
                .map(|k| {
                    let axis = axes.matrix().column(k).into_owned();
                    axis * (-axis.z.signum() * half_extents[k])
                })
                .sum::<nalgebra::Vector3<f64>>();
            Point3::from(world.translation.vector + offset)
        }
        Primitive::Cylinder { pose: local, radius, half_length } => {
            let world = pose * local;
            let axis = world.rotation * nalgebra::Vector3::z();
            let cap = Point3::from(world.translation.vector) - axis * (axis.z.signum() * half_length);
            // The rim point below the lower cap's centre: `down` without its axial part.
            let radial = down - axis * down.dot(&axis);
            let norm = radial.norm();
            if norm > 0.0 { cap + radial * (*radius / norm) } else { cap }
        }
        Primitive::ConvexHull { points } => points
            .iter()
            .map(|q| pose * q)
            .min_by(|a, b| a.z.total_cmp(&b.z))
            .unwrap_or_else(|| Point3::from(pose.translation.vector)),
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;

    #[test]
    fn the_shadow_hand_pool_has_the_candidates_and_tips() {
        let hand = SynthHand::shadow_hand().unwrap();
        assert_eq!(hand.contact_pool().len(), 136 + 5);
        assert_eq!(hand.keypoints().len(), 19);
        // Palm, lfmetacarpal and the 15 finger links carry collision geometry.
        assert_eq!(hand.link_shapes().len(), 17);
    }

    /// Each primitive's lowest point is no higher than any of many points sampled on it.
    #[test]
    fn lowest_points_are_lowest() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.4, -0.9, 1.3),
        );
        let local = Isometry3::from_parts(
            Translation3::new(0.01, 0.0, 0.02),
            UnitQuaternion::from_euler_angles(0.2, 0.5, 0.0),
        );
        let prims = [
            Primitive::Sphere { center: Point3::new(0.0, 0.01, 0.0), radius: 0.02 },
            Primitive::Capsule { a: Point3::origin(), b: Point3::new(0.0, 0.0, 0.05), radius: 0.01 },
            Primitive::Cuboid { pose: local, half_extents: Vector3::new(0.03, 0.01, 0.02) },
            Primitive::Cylinder { pose: local, radius: 0.02, half_length: 0.03 },
        ];
        for p in &prims {
            let low = lowest_point(p, &pose).z;
            let hand_to_world = pose;
            // Dense samples of each surface, by its own parametrisation.
            let samples: Vec<Point3<f64>> = sample_surface(p);
            let min = samples.iter().map(|q| (hand_to_world * q).z).fold(f64::INFINITY, f64::min);
            assert!(low <= min + 1e-12 && low > min - 2e-4, "{p:?}: {low} vs sampled {min}");
        }
    }

    fn sample_surface(p: &Primitive) -> Vec<Point3<f64>> {
        let n = 60;
        let angles = |i: usize| i as f64 / n as f64 * std::f64::consts::TAU;
        let sphere = |c: Point3<f64>, r: f64| {
            (0..n).flat_map(move |i| {
                (0..n).map(move |j| {
                    let (t, f) = (angles(i) / 2.0, angles(j));
                    c + Vector3::new(t.sin() * f.cos(), t.sin() * f.sin(), t.cos()) * r
                })
            })
        };
        match p {
            Primitive::Sphere { center, radius } => sphere(*center, *radius).collect(),
            Primitive::Capsule { a, b, radius } => sphere(*a, *radius).chain(sphere(*b, *radius)).collect(),
            Primitive::Cuboid { pose, half_extents } => (0..8)
                .map(|i| {
                    let s = |k: usize| if i >> k & 1 == 1 { 1.0 } else { -1.0 };
                    pose * Point3::new(s(0) * half_extents.x, s(1) * half_extents.y, s(2) * half_extents.z)
                })
                .collect(),
            Primitive::Cylinder { pose, radius, half_length } => (0..n)
                .flat_map(|i| {
                    [-1.0, 1.0].map(|s| {
                        pose * Point3::new(
                            radius * angles(i).cos(),
                            radius * angles(i).sin(),
                            s * half_length,
                        )
                    })
                })
                .collect(),
            Primitive::ConvexHull { points } => points.clone(),
        }
    }
}
