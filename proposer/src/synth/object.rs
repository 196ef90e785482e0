//! The object as grasp synthesis sees it: settled on the table at a given pose, with its signed
//! distance (for the contacts) and its surface points in the world (for the penetration
//! energy).
//!
//! `common::objects::Solid` answers inside tests and unsigned distances; the energy also needs
//! the sign and the direction, so the parts are indexed here the same way (one oriented parry
//! `TriMesh` per connected part, so a part's faces buried in another cannot fool the
//! pseudo-normal sign) and queried for the projection.
//!
//! Force closure reads a second normal, the *shading* normal ([`ContactNormal`]): a mesh
//! sampled from a smooth surface (a ball's facets) has face normals that stay constant while a
//! contact slides, so the net force of the contact normals would have no gradient at all. The
//! shading normal interpolates, across each triangle, corner normals averaged over the faces
//! that meet at the corner at less than [`SMOOTHING_ANGLE`], and so turns as the true surface
//! would. Faces meeting at a sharper angle (a box's edges) are not blended: a flat box keeps
//! its face normals.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3, convert};
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{TriMesh, TriMeshFlags, TrianglePointLocation};
use unidex_common::glam_bridge::{point_from_glam, point_to_glam, vector_from_glam};
use unidex_common::objects::{Degeneracy, Mesh, ObjectError, PointCloud, PreparedObject, check};

use crate::error::ProposerError;

/// Faces meeting at less than this dihedral angle (rad) are read as samples of one smooth
/// surface, and blended in the shading normal: the coarsest procedural ball turns 30° from
/// facet to facet, a box 90°.
pub const SMOOTHING_ANGLE: f32 = std::f32::consts::FRAC_PI_4;

/// An object at its pose on the table, ready for the energy's queries.
pub struct SceneObject {
    parts: Vec<Part>,
    pose: Isometry3<f64>,
    to_local: Isometry3<f32>,
    surface: Vec<Point3<f32>>,
    bound_center: Point3<f32>,
    bound_radius: f32,
}

/// The signed distance of a point to the object and its direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceDistance {
    /// Signed distance (m): negative inside the object.
    pub distance: f64,
    /// Unit outward surface normal at the point's projection, world frame: the gradient of the
    /// signed distance.
    pub normal: Vector3<f64>,
}

/// The shading normal at a point's projection and how it turns as the point moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactNormal {
    /// Unit outward shading normal, world frame.
    pub normal: Vector3<f64>,
    /// ∂normal/∂point (world frame): zero on flat faces, about (I − nnᵀ)/r on a ball of
    /// radius r.
    pub jacobian: Matrix3<f64>,
}

/// One connected part: its mesh and the corner normals of each triangle.
struct Part {
    mesh: TriMesh,
    /// Per triangle, the shading normal at each of its corners (object frame).
    corners: Vec<[Vector3<f32>; 3]>,
    /// Per triangle, whether any corner normal differs from the face's: only those shade.
    smooth: Vec<bool>,
}

impl Part {
    fn new(mesh: TriMesh) -> Self {
        let faces = mesh.indices();
        let normal =
            |f: usize| mesh.triangle(f as u32).normal().map_or_else(Vector3::zeros, vector_from_glam);
        let face_normals: Vec<Vector3<f32>> = (0..faces.len()).map(normal).collect();
        let mut incident = vec![Vec::new(); mesh.vertices().len()];
        for (f, face) in faces.iter().enumerate() {
            for &v in face {
                incident[v as usize].push(f);
            }
        }
        let vertex = |v: u32| point_from_glam(mesh.vertices()[v as usize]);
        // The angle of face `g` at its vertex `v`, the weight of its normal there.
        let corner_angle = |g: usize, v: u32| {
            let face = faces[g];
            let k = face.iter().position(|&u| u == v).unwrap_or(0);
            let at = vertex(v);
            let (a, b) = (vertex(face[(k + 1) % 3]) - at, vertex(face[(k + 2) % 3]) - at);
            a.angle(&b)
        };
        let cos_smooth = SMOOTHING_ANGLE.cos();
        let mut corners = Vec::with_capacity(faces.len());
        let mut smooth = Vec::with_capacity(faces.len());
        for (f, face) in faces.iter().enumerate() {
            let n_f = face_normals[f];
            let corner = |v: u32| {
                let sum: Vector3<f32> = incident[v as usize]
                    .iter()
                    .filter(|&&g| face_normals[g].dot(&n_f) >= cos_smooth)
                    .map(|&g| face_normals[g] * corner_angle(g, v))
                    .sum();
                sum.try_normalize(1e-12).unwrap_or(n_f)
            };
            let c = [corner(face[0]), corner(face[1]), corner(face[2])];
            smooth.push(c.iter().any(|c| (c - n_f).norm() > 1e-6));
            corners.push(c);
        }
        Self { mesh, corners, smooth }
    }
}

/// The nearest point of the object to a query, in the object frame.
struct Nearest {
    part: usize,
    triangle: u32,
    location: TrianglePointLocation,
    /// Query minus its projection.
    away: Vector3<f32>,
    /// Signed distance.
    distance: f32,
    inside: bool,
}

impl SceneObject {
    /// `mesh` and its surface `cloud` (both in the object frame) placed at `pose` (object frame
    /// → world). The caller settles the object; its resting pose is taken as it is.
    pub fn new(mesh: &Mesh, cloud: &PointCloud, pose: Isometry3<f64>) -> Result<Self, ProposerError> {
        check(mesh).map_err(ObjectError::Degenerate)?;
        if cloud.points.is_empty() {
            return Err(ProposerError::EmptyCloud);
        }
        let degenerate = |_| ObjectError::Degenerate(Degeneracy::NoFaces);
        let vertices = mesh.vertices.iter().map(point_to_glam).collect();
        let whole = TriMesh::with_flags(vertices, mesh.faces.clone(), TriMeshFlags::CONNECTED_COMPONENTS)
            .map_err(degenerate)?;
        let parts: Vec<Part> = whole
            .connected_component_meshes(TriMeshFlags::ORIENTED)
            .unwrap_or_default()
            .into_iter()
            .map(|part| part.map(Part::new))
            .collect::<Result<_, _>>()
            .map_err(degenerate)?;
        if parts.is_empty() {
            return Err(ObjectError::Degenerate(Degeneracy::NoFaces).into());
        }
        let pose32: Isometry3<f32> = convert(pose);
        let surface: Vec<Point3<f32>> = cloud.points.iter().map(|p| pose32 * p).collect();
        let bound_center =
            Point3::from(surface.iter().map(|p| p.coords).sum::<Vector3<f32>>() / surface.len() as f32);
        let bound_radius = surface.iter().map(|p| (p - bound_center).norm()).fold(0.0, f32::max);
        Ok(Self { parts, pose, to_local: pose32.inverse(), surface, bound_center, bound_radius })
    }

    /// A prepared library object at `pose`; errors name the object.
    pub fn from_prepared(object: &PreparedObject, pose: Isometry3<f64>) -> Result<Self, ProposerError> {
        Self::new(&object.mesh, &object.cloud, pose).map_err(|e| e.with_object(&object.id))
    }

    /// Object frame → world.
    #[must_use]
    pub fn pose(&self) -> &Isometry3<f64> {
        &self.pose
    }

    /// The object frame's origin in the world: the reference point of the force-closure
    /// torques (the canonical centre, see `common::objects::canonicalize`).
    #[must_use]
    pub fn center(&self) -> Point3<f64> {
        Point3::from(self.pose.translation.vector)
    }

    /// The surface cloud's points in the world.
    #[must_use]
    pub fn surface_points(&self) -> &[Point3<f32>] {
        &self.surface
    }

    /// A sphere around the surface points (world centre, radius in m).
    #[must_use]
    pub fn bounding_sphere(&self) -> (Point3<f32>, f32) {
        (self.bound_center, self.bound_radius)
    }

    /// Signed distance and outward normal at world point `p`: the minimum over the parts, as
    /// for any union of solids.
    #[must_use]
    pub fn signed_distance(&self, p: &Point3<f64>) -> SurfaceDistance {
        self.surface_distance(&self.nearest(p))
    }

    /// The signed distance at world point `p` and the shading normal of force closure there
    /// (see the module documentation).
    #[must_use]
    pub fn contact(&self, p: &Point3<f64>) -> (SurfaceDistance, ContactNormal) {
        let nearest = self.nearest(p);
        let surface = self.surface_distance(&nearest);
        (
            surface,
            self.shading(&nearest)
                .unwrap_or(ContactNormal { normal: surface.normal, jacobian: Matrix3::zeros() }),
        )
    }

    fn nearest(&self, p: &Point3<f64>) -> Nearest {
        let local = self.to_local * convert::<_, Point3<f32>>(*p);
        let q = point_to_glam(&local);
        let mut best: Option<Nearest> = None;
        for (index, part) in self.parts.iter().enumerate() {
            let (proj, (triangle, location)) = part.mesh.project_local_point_and_get_location(q, false);
            let away = local - point_from_glam(proj.point);
            let distance = if proj.is_inside { -away.norm() } else { away.norm() };
            if best.as_ref().is_none_or(|b| distance < b.distance) {
                best =
                    Some(Nearest { part: index, triangle, location, away, distance, inside: proj.is_inside });
            }
        }
        best.expect("a scene object has at least one part")
    }

    fn surface_distance(&self, n: &Nearest) -> SurfaceDistance {
        let part = &self.parts[n.part].mesh;
        let face = || part.triangle(n.triangle).normal().map(vector_from_glam);
        let sign = if n.inside { -1.0 } else { 1.0 };
        // Inside a face the face's own normal is exact; at an edge or a corner the signed
        // distance's gradient is the direction away from the projection (on the surface itself,
        // where that has no direction, the face's normal stands in).
        let normal = match n.location {
            TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => face(),
            _ if n.away.norm() > 1e-7 => Some(n.away * (sign / n.away.norm())),
            _ => face(),
        };
        let normal = normal.unwrap_or_else(Vector3::z);
        SurfaceDistance {
            distance: f64::from(n.distance),
            normal: self.pose.rotation * convert::<_, Vector3<f64>>(normal),
        }
    }

    /// The shading normal at the projection, or `None` on a triangle that does not shade.
    fn shading(&self, n: &Nearest) -> Option<ContactNormal> {
        let part = &self.parts[n.part];
        let t = n.triangle as usize;
        if !part.smooth[t] {
            return None;
        }
        let b = n.location.barycentric_coordinates()?;
        let corners = part.corners[t].map(convert::<_, Vector3<f64>>);
        let tri = part.mesh.triangle(n.triangle);
        let v = [tri.a, tri.b, tri.c].map(|p| convert::<_, Point3<f64>>(point_from_glam(p)));
        let m: Vector3<f64> = (0..3).map(|i| corners[i] * f64::from(b[i])).sum();
        // ∂m/∂x: the corners weighted by the gradients of the barycentric coordinates.
        let dm: Matrix3<f64> = match n.location {
            TrianglePointLocation::OnFace(..) => {
                let twice_area = (v[1] - v[0]).cross(&(v[2] - v[0]));
                let unit = twice_area.try_normalize(1e-18)?;
                let scale = 1.0 / twice_area.norm();
                // ∇bᵢ = n̂ × (edge opposite corner i, walked counter-clockwise) / 2A.
                (0..3)
                    .map(|i| {
                        corners[i] * (unit.cross(&(v[(i + 2) % 3] - v[(i + 1) % 3])) * scale).transpose()
                    })
                    .sum()
            }
            TrianglePointLocation::OnEdge(e, _) => {
                let (i, j) = [(0, 1), (1, 2), (0, 2)][e as usize];
                let d = v[j] - v[i];
                (corners[j] - corners[i]) * (d / d.norm_squared()).transpose()
            }
            TrianglePointLocation::OnVertex(_) | TrianglePointLocation::OnSolid => Matrix3::zeros(),
        };
        let length = m.norm();
        let normal = m / length;
        let jacobian = (Matrix3::identity() - normal * normal.transpose()) * dm / length;
        let rotation = self.pose.rotation.to_rotation_matrix();
        Some(ContactNormal {
            normal: rotation * normal,
            jacobian: rotation.matrix() * jacobian * rotation.matrix().transpose(),
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;
    use crate::synth::test_support::{bundled_ball, cuboid_object};

    #[test]
    fn box_distances_have_the_right_sign_and_normal() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.2, 0.1, 0.05),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let object = cuboid_object([0.05, 0.03, 0.05], pose);
        // Above the top face: 2 cm out, normal up.
        let above = object.signed_distance(&Point3::new(0.2, 0.1, 0.12));
        assert!((above.distance - 0.02).abs() < 1e-6, "{above:?}");
        assert!((above.normal - Vector3::z()).norm() < 1e-5);
        // Inside, nearest to the side that the quarter turn moved to −x: the box's local +y
        // half extent 0.03 now spans world x.
        let inside = object.signed_distance(&Point3::new(0.175, 0.1, 0.05));
        assert!((inside.distance + 0.005).abs() < 1e-6, "{inside:?}");
        assert!((inside.normal + Vector3::x()).norm() < 1e-5, "{inside:?}");
    }

    /// A ball's shading normal stays near the radial direction and turns outward as the point
    /// moves (a convex surface: positive trace, of the order of 2/r, the bundled ball's dents
    /// making it uneven), its Jacobian matching central differences; a box's is its face
    /// normal, still.
    #[test]
    fn a_ball_shades_with_turning_normals_and_a_box_with_still_faces() {
        let r = 0.05;
        let ball = bundled_ball(r as f32);
        let c = ball.center();
        let eps = 1e-6;
        for (k, d) in
            [[0.3, 0.5, 0.8], [-0.9, 0.2, 0.1], [0.05, -0.7, -0.6], [0.61, 0.62, -0.05]].iter().enumerate()
        {
            let radial = Vector3::from(*d).normalize();
            let x = c + radial * r;
            let (_, shading) = ball.contact(&x);
            assert!(shading.normal.angle(&radial) < 0.25, "{k}: {shading:?} against {radial}");
            let trace = shading.jacobian.trace() * r;
            assert!((0.5..4.0).contains(&trace), "{k}: trace {trace}/r");
            for axis in 0..3 {
                let mut step = Vector3::zeros();
                step[axis] = eps;
                let numeric =
                    (ball.contact(&(x + step)).1.normal - ball.contact(&(x - step)).1.normal) / (2.0 * eps);
                let analytic = shading.jacobian.column(axis);
                // The mesh is queried in f32: agreement to a per cent of the Jacobian.
                assert!(
                    (numeric - analytic).norm() < 1e-2 * shading.jacobian.norm(),
                    "{k},{axis}: {numeric} vs {analytic}"
                );
            }
        }
        let block = cuboid_object([0.05, 0.03, 0.05], Isometry3::identity());
        let (surface, shading) = block.contact(&Point3::new(0.01, 0.02, 0.06));
        assert_eq!(shading.normal, surface.normal);
        assert_eq!(shading.jacobian, Matrix3::zeros());
    }
}
