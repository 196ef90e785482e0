//! The object as grasp synthesis sees it: settled on the table at a given pose, with its signed
//! distance (for the contacts) and its surface points in the world (for the penetration
//! energy).
//!
//! `common::objects::Solid` answers inside tests and unsigned distances; the energy also needs
//! the sign and the direction, so the parts are indexed here the same way (one oriented parry
//! `TriMesh` per connected part, so a part's faces buried in another cannot fool the
//! pseudo-normal sign) and queried for the projection.

use nalgebra::{Isometry3, Point3, Vector3, convert};
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{TriMesh, TriMeshFlags, TrianglePointLocation};
use unidex_common::glam_bridge::{point_from_glam, point_to_glam, vector_from_glam};
use unidex_common::objects::{Degeneracy, Mesh, ObjectError, PointCloud, PreparedObject, check};

use crate::error::ProposerError;

/// An object at its pose on the table, ready for the energy's queries.
pub struct SceneObject {
    parts: Vec<TriMesh>,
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
        let parts = whole
            .connected_component_meshes(TriMeshFlags::ORIENTED)
            .unwrap_or_default()
            .into_iter()
            .collect::<Result<Vec<_>, _>>()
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
        let local = self.to_local * convert::<_, Point3<f32>>(*p);
        let q = point_to_glam(&local);
        let mut best = (f32::INFINITY, Vector3::z());
        for part in &self.parts {
            let (proj, (triangle, location)) = part.project_local_point_and_get_location(q, false);
            let away = local - point_from_glam(proj.point);
            let sign = if proj.is_inside { -1.0 } else { 1.0 };
            let distance = sign * away.norm();
            if distance < best.0 {
                let face = || part.triangle(triangle).normal().map(vector_from_glam);
                // Inside a face the face's own normal is exact; at an edge or a corner the
                // signed distance's gradient is the direction away from the projection (on the
                // surface itself, where that has no direction, the face's normal stands in).
                let normal = match location {
                    TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => face(),
                    _ if away.norm() > 1e-7 => Some(away * (sign / away.norm())),
                    _ => face(),
                };
                best = (distance, normal.unwrap_or_else(Vector3::z));
            }
        }
        let rotation: nalgebra::UnitQuaternion<f64> = self.pose.rotation;
        SurfaceDistance { distance: f64::from(best.0), normal: rotation * convert::<_, Vector3<f64>>(best.1) }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;
    use crate::test_support::cuboid_object;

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
}
