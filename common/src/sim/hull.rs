//! [`Hull`]: the collider of a convex piece (an object's, or a hand mesh's): parry's
//! `ConvexPolyhedron`, except for the faces it hands to contact generation.
//!
//! Contact generation asks a shape for its face towards the other body, as at most four
//! vertices. parry 0.31's `ConvexPolyhedron` answers with the first four corners of the face
//! (its source marks it "TODO"): on a cylinder's 48-sided cap, four neighbouring corners, one
//! eighth of the rim. A can standing on its cap then rests on that sliver, tips over its edge
//! and sinks through the table, whose other contacts all come from the same sliver; a flat
//! disc dropped on the table fell through it and slid away under it (`BENCHMARKS.md`,
//! "Grasp synthesis", "Fingers kept out of the object, …", finding 4). [`Hull`] gives four corners spread evenly around the
//! face instead, the first the one nearest the contact, or the deepest when there is no contact
//! point to go by (as parry's own cylinders approximate their caps by an inscribed square
//! turned towards the contact). Faces of three or four corners are exact either way, and
//! everything else is the polyhedron's.

use rapier3d::parry::bounding_volume::{Aabb, BoundingSphere};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::parry::query::{PointProjection, PointQuery, Ray, RayCast, RayIntersection};
use rapier3d::parry::shape::{
    ConvexPolyhedron, FeatureId, PackedFeatureId, PolygonalFeature, PolygonalFeatureMap, Shape, ShapeType,
    SubShapeId, SupportMap, TypedShape,
};
use rapier3d::prelude::{ColliderBuilder, Pose, Real, SharedShape, Vector};

/// How much further along the support direction a face's corner must be than the one kept
/// before it is taken as the deepest (m): well above the rounding of a resting face, well
/// below any tilt that matters.
const DEEPER: Real = 1e-4;

/// A convex polyhedron whose support faces keep their extent (see the module docs).
#[derive(Clone, Debug)]
pub(crate) struct Hull(ConvexPolyhedron);

impl Hull {
    /// The convex hull of `points`; `None` when they span no volume.
    pub(crate) fn new(points: &[Vector]) -> Option<Self> {
        ConvexPolyhedron::from_convex_hull(points).map(Self)
    }

    /// The collider of the convex hull of `points` (its frame is theirs); `None` when they
    /// span no volume. What the sim builds from every convex piece, object's and hand's.
    pub(crate) fn collider(points: &[Vector]) -> Option<ColliderBuilder> {
        Self::new(points).map(|hull| ColliderBuilder::new(SharedShape::new(hull)))
    }

    /// The face of `self` most facing `dir`, as four of its corners spread around it; the first
    /// is the corner nearest `hint` when one is given.
    fn support_face(&self, dir: Vector, hint: Option<Vector>, out: &mut PolygonalFeature) {
        let poly = &self.0;
        let faces = poly.faces();
        // The first of equally facing faces, as the polyhedron picks.
        let best = (1..faces.len())
            .fold(0, |best, f| if faces[f].normal.dot(dir) > faces[best].normal.dot(dir) { f } else { best });
        let face = &faces[best];
        let first = face.first_vertex_or_edge as usize;
        let n = face.num_vertices_or_edges as usize;
        let vertices = &poly.vertices_adj_to_face()[first..first + n];
        let edges = &poly.edges_adj_to_face()[first..first + n];
        let points = poly.points();
        // A face of up to four corners is itself, in parry's order. A larger one starts at the
        // corner nearest the contact or, with no contact to go by (the table's test), at the
        // corner furthest along `dir`, the deepest of a tilted face; a face lying flat (no
        // corner DEEPER further along than the first) keeps its first, so a resting cap's
        // contacts stay where they are from step to step.
        let corner = |k: usize| points[vertices[k] as usize];
        let start = match hint {
            _ if n <= 4 => 0,
            Some(h) => (1..n).fold(0, |best, k| {
                if corner(k).distance_squared(h) < corner(best).distance_squared(h) { k } else { best }
            }),
            None => {
                (1..n).fold(
                    0,
                    |best, k| {
                        if corner(k).dot(dir) > corner(best).dot(dir) + DEEPER { k } else { best }
                    },
                )
            }
        };
        let count = n.min(4);
        for j in 0..count {
            // n ≤ 4: every corner in order; otherwise corners a quarter of the way round apart.
            let k = (start + (j * n + count / 2) / count) % n;
            out.vertices[j] = points[vertices[k] as usize];
            out.vids[j] = PackedFeatureId::vertex(vertices[k]);
            // The face's edge leaving corner k, where the quad has a chord: an id only matches
            // contacts from step to step, and these are distinct and stable.
            out.eids[j] = PackedFeatureId::edge(edges[k]);
        }
        out.fid = PackedFeatureId::face(best as u32);
        out.num_vertices = count;
    }
}

impl SupportMap for Hull {
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.0.local_support_point(dir)
    }
}

impl PolygonalFeatureMap for Hull {
    fn local_support_feature(&self, dir: Vector, out: &mut PolygonalFeature) {
        self.support_face(dir, None, out);
    }

    fn local_support_feature_toward(&self, dir: Vector, hint: Vector, out: &mut PolygonalFeature) {
        self.support_face(dir, Some(hint), out);
    }

    fn is_convex_polyhedron(&self) -> bool {
        true
    }
}

impl RayCast for Hull {
    fn cast_local_ray_and_get_normal(
        &self,
        ray: &Ray,
        max_time_of_impact: Real,
        solid: bool,
    ) -> Option<RayIntersection> {
        self.0.cast_local_ray_and_get_normal(ray, max_time_of_impact, solid)
    }
}

impl PointQuery for Hull {
    fn project_local_point(&self, pt: Vector, solid: bool) -> PointProjection {
        self.0.project_local_point(pt, solid)
    }

    fn project_local_point_and_get_feature(&self, pt: Vector) -> (PointProjection, FeatureId) {
        self.0.project_local_point_and_get_feature(pt)
    }
}

impl Shape for Hull {
    fn compute_local_aabb(&self) -> Aabb {
        self.0.compute_local_aabb()
    }

    fn compute_local_bounding_sphere(&self) -> BoundingSphere {
        self.0.compute_local_bounding_sphere()
    }

    fn compute_aabb(&self, position: &Pose) -> Aabb {
        self.0.compute_aabb(position)
    }

    fn clone_dyn(&self) -> Box<dyn Shape> {
        Box::new(self.clone())
    }

    fn scale_dyn(&self, scale: Vector, _num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        Some(Box::new(Self(self.0.clone().scaled(scale)?)))
    }

    fn mass_properties(&self, density: Real) -> MassProperties {
        self.0.mass_properties(density)
    }

    fn is_convex(&self) -> bool {
        true
    }

    fn shape_type(&self) -> ShapeType {
        ShapeType::Custom
    }

    fn as_typed_shape(&self) -> TypedShape<'_> {
        TypedShape::Custom(self)
    }

    fn ccd_thickness(&self) -> Real {
        self.0.ccd_thickness()
    }

    fn ccd_angular_thickness(&self) -> Real {
        self.0.ccd_angular_thickness()
    }

    fn as_support_map(&self) -> Option<&dyn SupportMap> {
        Some(self)
    }

    fn as_polygonal_feature_map(&self) -> Option<(&dyn PolygonalFeatureMap, Real)> {
        Some((self, 0.0))
    }

    fn feature_normal_at_point(
        &self,
        subshape: SubShapeId,
        feature: FeatureId,
        point: Vector,
    ) -> Option<Vector> {
        self.0.feature_normal_at_point(subshape, feature, point)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A prism over a regular `n`-gon of radius 1, its axis along z from −h to h.
    fn prism(n: usize, h: f32) -> Vec<Vector> {
        (0..n)
            .flat_map(|i| {
                let a = std::f32::consts::TAU * i as f32 / n as f32;
                [Vector::new(a.cos(), a.sin(), -h), Vector::new(a.cos(), a.sin(), h)]
            })
            .collect()
    }

    fn feature(hull: &Hull, dir: Vector, hint: Option<Vector>) -> PolygonalFeature {
        let mut f = PolygonalFeature::default();
        match hint {
            Some(h) => hull.local_support_feature_toward(dir, h, &mut f),
            None => hull.local_support_feature(dir, &mut f),
        }
        f
    }

    /// A 48-gon cap gives four corners a quarter turn apart (the inscribed square, area 2 of
    /// the cap's ~π), the first the one nearest the hint.
    #[test]
    fn a_many_sided_face_is_spread_over_four_corners() {
        let hull = Hull::new(&prism(48, 0.1)).unwrap();
        let down = feature(&hull, -Vector::Z, None);
        assert_eq!(down.num_vertices, 4);
        let v = &down.vertices;
        assert!(v.iter().all(|p| (p.z + 0.1).abs() < 1e-6), "{v:?}");
        let area = (v[2] - v[0]).cross(v[3] - v[1]).length() / 2.0;
        assert!((area - 2.0).abs() < 1e-3, "area {area}");
        let hint = Vector::new(-0.6, 0.7, -0.1);
        let toward = feature(&hull, -Vector::Z, Some(hint));
        let nearest = prism(48, 0.1)
            .into_iter()
            .filter(|p| p.z < 0.0)
            .min_by(|a, b| a.distance(hint).total_cmp(&b.distance(hint)))
            .unwrap();
        assert!(toward.vertices[0].distance(nearest) < 1e-5, "{:?} vs {nearest:?}", toward.vertices[0]);
        let vids = toward.vids;
        assert!((0..4).all(|i| (0..i).all(|j| vids[i] != vids[j])), "{vids:?}");
        // No contact point (the table's query): a tilted direction starts at the deepest corner,
        // the one at −x; straight down keeps the face's own first corner, step after step.
        let tilted = feature(&hull, Vector::new(-0.1, 0.0, -1.0).normalize(), None);
        assert!(tilted.vertices[0].distance(Vector::new(-1.0, 0.0, -0.1)) < 1e-5, "{:?}", tilted.vertices[0]);
        let mut first = PolygonalFeature::default();
        ConvexPolyhedron::from_convex_hull(&prism(48, 0.1))
            .unwrap()
            .local_support_feature(-Vector::Z, &mut first);
        assert_eq!(down.vertices[0], first.vertices[0]);
    }

    /// Faces of four corners or fewer are given whole, as the polyhedron itself gives them.
    #[test]
    fn small_faces_are_the_polyhedrons() {
        for n in [3, 4] {
            let points = prism(n, 0.5);
            let hull = Hull::new(&points).unwrap();
            let poly = ConvexPolyhedron::from_convex_hull(&points).unwrap();
            for dir in [Vector::Z, -Vector::Z, Vector::new(1.0, 0.1, 0.0), Vector::new(-0.3, -1.0, 0.2)] {
                let mut expected = PolygonalFeature::default();
                poly.local_support_feature(dir, &mut expected);
                let got = feature(&hull, dir, Some(Vector::new(0.3, 0.2, 0.1)));
                assert_eq!(got.num_vertices, expected.num_vertices);
                assert_eq!(got.vertices[..got.num_vertices], expected.vertices[..got.num_vertices]);
            }
        }
    }
}
