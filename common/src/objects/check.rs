//! Is a mesh usable as a solid object? The one gate every imported and generated mesh passes.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::error::Degeneracy;
use super::mesh::Mesh;

/// Relative size below which an extent counts as zero: a dimension under a millionth of the
/// object's largest one is numerical noise, not geometry.
const FLAT: f64 = 1e-6;

/// What [`check`] measured on a usable mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshReport {
    /// Directed edges without exactly one opposite edge; zero for a watertight mesh.
    pub unmatched_edges: usize,
    /// Total surface area (mesh units²).
    pub area: f64,
    /// Divergence-theorem volume (mesh units³); only meaningful when watertight.
    pub signed_volume: f64,
}

impl MeshReport {
    /// Whether the surface is closed and consistently oriented. An open mesh is still usable
    /// (it is voxelised and sampled like any other) but its volume and inside tests are
    /// approximate, so callers warn about it.
    #[must_use]
    pub fn is_watertight(&self) -> bool {
        self.unmatched_edges == 0
    }
}

/// Refuses meshes that cannot stand for a solid: no faces, out-of-range indices, NaN or
/// infinite coordinates, zero area, all points collinear or coplanar, or a closed surface
/// enclosing no volume. Open surfaces pass; the report says so.
pub fn check(mesh: &Mesh) -> Result<MeshReport, Degeneracy> {
    if mesh.faces.is_empty() {
        return Err(Degeneracy::NoFaces);
    }
    let n = mesh.vertices.len();
    if let Some(face) = mesh.faces.iter().position(|f| f.iter().any(|&v| v as usize >= n)) {
        return Err(Degeneracy::IndexOutOfRange { face });
    }
    if let Some(vertex) = mesh.vertices.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(Degeneracy::NonFinite { vertex });
    }

    // The spread of the vertices along their principal axes decides lines and planes.
    let extents = principal_extents(mesh);
    let largest = extents[0];
    if largest <= 0.0 || extents[1] <= FLAT * largest {
        return Err(Degeneracy::Collinear);
    }
    let area = mesh.area();
    if area <= FLAT * FLAT * largest * largest {
        return Err(Degeneracy::ZeroArea);
    }
    if extents[2] <= FLAT * largest {
        return Err(Degeneracy::ZeroVolume);
    }
    let unmatched_edges = mesh.unmatched_edges();
    let signed_volume = mesh.signed_volume();
    if unmatched_edges == 0 && signed_volume.abs() <= FLAT * largest.powi(3) {
        return Err(Degeneracy::ZeroVolume);
    }
    Ok(MeshReport { unmatched_edges, area, signed_volume })
}

/// Standard deviations of the vertices along their principal axes, largest first.
fn principal_extents(mesh: &Mesh) -> [f64; 3] {
    let n = mesh.vertices.len() as f64;
    let mean: Vector3<f64> = mesh.vertices.iter().map(|p| p.coords.cast::<f64>()).sum::<Vector3<f64>>() / n;
    let cov: Matrix3<f64> = mesh
        .vertices
        .iter()
        .map(|p| {
            let d = p.coords.cast::<f64>() - mean;
            d * d.transpose()
        })
        .sum::<Matrix3<f64>>()
        / n;
    let mut sd = SymmetricEigen::new(cov).eigenvalues.map(|l| l.max(0.0).sqrt());
    sd.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    [sd[0], sd[1], sd[2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn tri(points: [[f32; 3]; 3]) -> Mesh {
        Mesh::new(points.map(Point3::from).to_vec(), vec![[0, 1, 2]])
    }

    #[test]
    fn each_degeneracy_is_named() {
        assert_eq!(check(&Mesh::default()), Err(Degeneracy::NoFaces));
        let mut bad_index = tri([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        bad_index.faces[0][2] = 7;
        assert_eq!(check(&bad_index), Err(Degeneracy::IndexOutOfRange { face: 0 }));
        let nan = tri([[0.0; 3], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        assert_eq!(check(&nan), Err(Degeneracy::NonFinite { vertex: 1 }));
        let line = tri([[0.0; 3], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]);
        assert_eq!(check(&line), Err(Degeneracy::Collinear));
        let mut slivers = tri([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        slivers.vertices.push(Point3::new(0.0, 0.0, 1.0));
        slivers.faces = vec![[0, 1, 1], [2, 3, 3]];
        assert_eq!(check(&slivers), Err(Degeneracy::ZeroArea));
        let flat = tri([[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        assert_eq!(check(&flat), Err(Degeneracy::ZeroVolume));
    }
}
