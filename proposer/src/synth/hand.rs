//! The hand as grasp synthesis sees it: its kinematic chain, the contact candidates, the
//! self-penetration keypoints, its collision primitives split per link, and its fingers as
//! chains of balls.

use nalgebra::{Point3, convert};
use unidex_common::hand::{HandModel, HandPoints, HandSdf, LinkPoint, Primitive};

use crate::error::ProposerError;
use crate::synth::chain::HandChain;
use crate::synth::coupling::Coupling;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shadow_hand_pool_has_the_candidates_and_tips() {
        let hand = SynthHand::shadow_hand().unwrap();
        assert_eq!(hand.contact_pool().len(), 136 + 5);
        assert_eq!(hand.keypoints().len(), 19);
        // Palm, lfmetacarpal and the 15 finger links carry collision geometry.
        assert_eq!(hand.link_shapes().len(), 17);
    }
}
