//! Inside/outside and distance queries against the solid a mesh bounds, by parry.
//!
//! A mesh may be a union of closed parts (see [`Mesh`]); each part becomes its own oriented
//! parry `TriMesh`, because a part's faces buried inside another part would fool a single
//! pseudo-normal inside test.

use nalgebra::Point3;
use parry3d::query::PointQuery;
use parry3d::shape::{TriMesh, TriMeshFlags};

use crate::glam_bridge::{point_from_glam, point_to_glam};

use super::check::check;
use super::error::{Degeneracy, ObjectError, Result};
use super::mesh::Mesh;

/// A mesh prepared for point queries.
pub struct Solid {
    parts: Vec<TriMesh>,
    /// For each face of the source mesh, the part it belongs to.
    face_part: Vec<u32>,
}

impl Solid {
    /// Splits `mesh` into its connected parts and indexes each for queries. The mesh should be
    /// watertight and outward-facing (an open one gives approximate inside tests).
    pub fn new(mesh: &Mesh) -> Result<Self> {
        check(mesh).map_err(ObjectError::Degenerate)?;
        let vertices = mesh.vertices.iter().map(point_to_glam).collect();
        let whole = TriMesh::with_flags(vertices, mesh.faces.clone(), TriMeshFlags::CONNECTED_COMPONENTS)
            .map_err(|_| ObjectError::Degenerate(Degeneracy::NoFaces))?;
        let face_part = whole.connected_components().map(|cc| cc.face_colors.clone()).unwrap_or_default();
        let parts = whole
            .connected_component_meshes(TriMeshFlags::ORIENTED)
            .unwrap_or_default()
            .into_iter()
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| ObjectError::Degenerate(Degeneracy::NoFaces))?;
        Ok(Self { parts, face_part })
    }

    /// Number of connected parts.
    #[must_use]
    pub fn part_count(&self) -> usize {
        self.parts.len()
    }

    /// The part face `face` of the source mesh belongs to.
    #[must_use]
    pub fn part_of_face(&self, face: usize) -> usize {
        self.face_part[face] as usize
    }

    /// Whether `p` is inside the solid (inside any part).
    #[must_use]
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        let q = point_to_glam(p);
        self.parts.iter().any(|m| m.contains_local_point(q))
    }

    /// Whether `p` is inside some part other than `part`: a point sampled on `part`'s surface
    /// for which this holds is buried inside the union, not on its surface.
    #[must_use]
    pub fn contains_outside_part(&self, p: &Point3<f32>, part: usize) -> bool {
        let q = point_to_glam(p);
        self.parts.iter().enumerate().any(|(i, m)| i != part && m.contains_local_point(q))
    }

    /// Distance from `p` to the nearest point on any part's surface.
    #[must_use]
    pub fn distance_to_surface(&self, p: &Point3<f32>) -> f32 {
        let q = point_to_glam(p);
        self.parts
            .iter()
            .map(|m| (point_from_glam(m.project_local_point(q, false).point) - p).norm())
            .fold(f32::INFINITY, f32::min)
    }
}
