//! The plain triangle mesh every part of the object library passes around.

use std::collections::HashMap;
use std::io::{self, Write};

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::error::{ObjectError, Result};
use crate::glam_bridge::{point_from_glam, point_to_glam};

/// An indexed triangle mesh in metres (or canonical units before scaling).
///
/// Triangles are counter-clockwise seen from outside, so `(b - a) × (c - a)` points outward.
/// A mesh may be a union of several closed parts (the mug and the hammer are): every consumer
/// here treats it as the union of its parts' solids.
///
/// Faces index into `vertices`; meshes from outside are run through
/// [`check`](fn@super::check) before anything indexes them, so no method panics on user data.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f32>>,
    /// Triangles as vertex indices, outward-facing counter-clockwise.
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// A mesh from its parts.
    #[must_use]
    pub fn new(vertices: Vec<Point3<f32>>, faces: Vec<[u32; 3]>) -> Self {
        Self { vertices, faces }
    }

    /// The convex hull of `points`, by parry: closed, outward-facing, no interior points.
    ///
    /// parry's quickhull can return a folded surface (closed but not convex) on clusters of
    /// exactly coplanar points, which clipped and voxel-aligned geometry is full of. As qhull
    /// does with its `QJ` option, a folded result is retried on the points joggled by a
    /// deterministic random offset (1e-6, then 1e-5, then 1e-4 of their largest coordinate)
    /// that breaks the coplanarity without moving the hull measurably.
    pub fn hull_of(points: &[Point3<f32>]) -> Result<Self> {
        let hull = |points: &[Point3<f32>]| -> Result<Self> {
            let glam: Vec<_> = points.iter().map(point_to_glam).collect();
            let (vertices, faces) = parry3d::transformation::try_convex_hull(&glam)
                .map_err(|e| ObjectError::ConvexHull(format!("{e:?}")))?;
            Ok(Self::new(vertices.into_iter().map(point_from_glam).collect(), faces))
        };
        let first = hull(points)?;
        if first.is_convex() {
            return Ok(first);
        }
        let extent = points.iter().map(|p| p.coords.amax()).fold(0.0, f32::max);
        let rng = &mut ChaCha8Rng::seed_from_u64(points.len() as u64);
        for joggle in [1e-6, 1e-5, 1e-4] {
            let amount = joggle * extent;
            let joggled: Vec<_> = points
                .iter()
                .map(|p| p + Vector3::from_fn(|_, _| rng.random_range(-amount..=amount)))
                .collect();
            let retry = hull(&joggled)?;
            if retry.is_convex() {
                return Ok(retry);
            }
        }
        Err(ObjectError::ConvexHull(
            "parry returned a non-convex hull, even after joggling the points".into(),
        ))
    }

    /// Whether every vertex lies on the inner side of every face's plane, within 1e-5 of the
    /// mesh's size (f32 rounding of the hull's vertices stays well below that). Sliver faces
    /// (height under a millionth of their length) are skipped: their normals are rounding
    /// noise, and their neighbours bound the hull there.
    fn is_convex(&self) -> bool {
        let size = self.vertices.iter().map(|p| p.coords.norm()).fold(0.0, f32::max);
        let tol = 1e-5 * size.max(f32::MIN_POSITIVE);
        (0..self.faces.len()).all(|i| {
            let [a, b, c] = self.triangle(i);
            let n = self.face_cross(i);
            let longest = [(b - a).norm(), (c - b).norm(), (a - c).norm()].into_iter().fold(0.0, f32::max);
            if n.norm() <= 1e-6 * longest * longest {
                return true;
            }
            let n = n.normalize();
            let d = n.dot(&a.coords);
            self.vertices.iter().all(|p| n.dot(&p.coords) - d <= tol)
        })
    }

    /// The three corners of face `i`.
    #[must_use]
    pub fn triangle(&self, i: usize) -> [Point3<f32>; 3] {
        self.faces[i].map(|v| self.vertices[v as usize])
    }

    /// Face `i`'s area-weighted normal: `(b - a) × (c - a)`, twice the area long.
    #[must_use]
    pub fn face_cross(&self, i: usize) -> Vector3<f32> {
        let [a, b, c] = self.triangle(i);
        (b - a).cross(&(c - a))
    }

    /// Total surface area.
    #[must_use]
    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|i| 0.5 * f64::from(self.face_cross(i).norm())).sum()
    }

    /// Enclosed volume by the divergence theorem: positive for an outward-facing closed mesh,
    /// negative for an inside-out one, meaningless for an open one. Overlapping parts of a union
    /// count twice.
    #[must_use]
    pub fn signed_volume(&self) -> f64 {
        let sum: f64 = (0..self.faces.len())
            .map(|i| {
                let [a, b, c] = self.triangle(i).map(|p| p.coords.cast::<f64>());
                a.dot(&b.cross(&c))
            })
            .sum();
        sum / 6.0
    }

    /// Number of directed edges that are not matched by exactly one opposite edge: zero for a
    /// closed, consistently oriented, edge-manifold surface.
    #[must_use]
    pub fn unmatched_edges(&self) -> usize {
        let mut count: HashMap<(u32, u32), i32> = HashMap::with_capacity(self.faces.len() * 3);
        for f in &self.faces {
            for k in 0..3 {
                *count.entry((f[k], f[(k + 1) % 3])).or_default() += 1;
            }
        }
        count.iter().filter(|&(&(a, b), &n)| n != 1 || count.get(&(b, a)).copied() != Some(1)).count()
    }

    /// Whether the surface is closed and consistently oriented (see [`Mesh::unmatched_edges`]).
    #[must_use]
    pub fn is_watertight(&self) -> bool {
        self.unmatched_edges() == 0
    }

    /// The same surface with exactly coincident vertices merged, unused vertices dropped and
    /// faces that collapse onto a repeated vertex removed. Triangle-soup files (STL always, OBJ
    /// often) only become watertight after this. Surviving vertices keep their order, so an
    /// already welded mesh comes back unchanged.
    #[must_use]
    pub fn welded(&self) -> Self {
        // `+ 0.0` turns -0.0 into 0.0 so both spellings of zero weld together.
        let key = |p: &Point3<f32>| [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f32::to_bits);
        let mut first_of: HashMap<[u32; 3], u32> = HashMap::with_capacity(self.vertices.len());
        let merged: Vec<u32> = (0..self.vertices.len() as u32)
            .map(|i| *first_of.entry(key(&self.vertices[i as usize])).or_insert(i))
            .collect();
        let faces: Vec<[u32; 3]> = self
            .faces
            .iter()
            .map(|f| f.map(|v| merged[v as usize]))
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect();
        // Renumber the vertices still in use, in their original order.
        let mut used = vec![false; self.vertices.len()];
        for &v in faces.iter().flatten() {
            used[v as usize] = true;
        }
        let mut vertices = Vec::new();
        let mut new_index = vec![u32::MAX; self.vertices.len()];
        for (i, _) in used.iter().enumerate().filter(|(_, u)| **u) {
            new_index[i] = vertices.len() as u32;
            vertices.push(self.vertices[i]);
        }
        let faces = faces.into_iter().map(|f| f.map(|v| new_index[v as usize])).collect();
        Self { vertices, faces }
    }

    /// Every vertex moved by `f`. A reflecting `f` turns the mesh inside out: follow it with
    /// [`Mesh::flipped`].
    #[must_use]
    pub fn map_points(mut self, f: impl Fn(Point3<f32>) -> Point3<f32>) -> Self {
        for p in &mut self.vertices {
            *p = f(*p);
        }
        self
    }

    /// The same mesh scaled about the origin.
    #[must_use]
    pub fn scaled(self, factor: f32) -> Self {
        self.map_points(|p| p * factor)
    }

    /// The same surface facing the other way.
    #[must_use]
    pub fn flipped(mut self) -> Self {
        for f in &mut self.faces {
            f.swap(1, 2);
        }
        self
    }

    /// Adds `other` as a further part of this mesh (a union of solids, see [`Mesh`]).
    pub fn append(&mut self, other: &Mesh) {
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.faces.extend(other.faces.iter().map(|f| f.map(|v| v + offset)));
    }

    /// A hash of the exact vertex and face data: the key of everything cached per mesh.
    #[must_use]
    pub fn content_hash(&self) -> blake3::Hash {
        let mut h = blake3::Hasher::new();
        h.update(&(self.vertices.len() as u64).to_le_bytes());
        h.update(&(self.faces.len() as u64).to_le_bytes());
        for p in &self.vertices {
            for c in p.coords.iter() {
                h.update(&c.to_le_bytes());
            }
        }
        for f in &self.faces {
            for v in f {
                h.update(&v.to_le_bytes());
            }
        }
        h.finalize()
    }

    /// Writes the mesh as Wavefront OBJ text (1-based indices), readable by any mesh viewer and
    /// by [`load_mesh`](super::load_mesh).
    pub fn write_obj(&self, mut out: impl Write) -> io::Result<()> {
        writeln!(out, "# unidex object: {} vertices, {} faces", self.vertices.len(), self.faces.len())?;
        for p in &self.vertices {
            writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for [a, b, c] in &self.faces {
            writeln!(out, "f {} {} {}", a + 1, b + 1, c + 1)?;
        }
        out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit tetrahedron, outward-facing.
    fn tetra() -> Mesh {
        Mesh::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(0.0, 0.0, 1.0),
            ],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    #[test]
    fn tetrahedron_measures() {
        let t = tetra();
        assert!(t.is_watertight());
        assert!((t.signed_volume() - 1.0 / 6.0).abs() < 1e-9);
        assert!((t.clone().flipped().signed_volume() + 1.0 / 6.0).abs() < 1e-9);
        let expected_area = 1.5 + 3f64.sqrt() / 2.0;
        assert!((t.area() - expected_area).abs() < 1e-6);
    }

    #[test]
    fn missing_face_is_open_and_inconsistent_face_is_caught() {
        let mut open = tetra();
        open.faces.pop();
        assert_eq!(open.unmatched_edges(), 3);
        let mut twisted = tetra();
        twisted.faces[3].swap(1, 2);
        assert!(!twisted.is_watertight());
    }

    #[test]
    fn welding_a_triangle_soup_closes_it() {
        let t = tetra();
        let mut soup = Mesh::default();
        for i in 0..t.faces.len() {
            let tri = t.triangle(i);
            soup.append(&Mesh::new(tri.to_vec(), vec![[0, 1, 2]]));
        }
        assert!(!soup.is_watertight());
        let welded = soup.welded();
        assert_eq!(welded.vertices.len(), 4);
        assert!(welded.is_watertight());
        assert_eq!(t.welded(), t, "an already welded mesh keeps its numbering");
    }

    #[test]
    fn content_hash_sees_every_coordinate() {
        let t = tetra();
        let mut moved = t.clone();
        moved.vertices[3].z = 1.0 + f32::EPSILON;
        assert_ne!(t.content_hash(), moved.content_hash());
        assert_eq!(t.content_hash(), tetra().content_hash());
    }
}
