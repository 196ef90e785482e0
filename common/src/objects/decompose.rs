//! Convex decomposition by parry's VHACD, for simulation colliders.

use parry3d::transformation::vhacd::{VHACD, VHACDParameters};
use serde::{Deserialize, Serialize};

use crate::glam_bridge::{point_from_glam, point_to_glam};

use super::check::check;
use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use super::solid::Solid;

/// How meshes are cut into convex pieces. The defaults keep one object under about 0.6 s on
/// one core, with the pieces' union covering its whole volume (see the coverage test).
///
/// VHACD cuts along axis-aligned planes, so thin-walled hollow objects (mugs, bowls) come out
/// with pieces that fill part of their cavity; more `max_pieces` and a lower `concavity`
/// reduce that at linear cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DecompositionParams {
    /// Voxels along the longest side of the mesh's bounding box. Default 64: detail down to
    /// about 1/32 of the object's size.
    pub resolution: u32,
    /// Concavity a piece may keep before it is split, as a fraction of the whole mesh's hull
    /// volume (dimensionless). Default 0.0025.
    pub concavity: f32,
    /// Most pieces per object. VHACD splits in binary rounds, so this acts as the power of
    /// two at or below it, and at least 4. Default 32: enough to open most of a mug's cavity,
    /// still cheap for rapier's contact tests.
    pub max_pieces: u32,
    /// Candidate cutting planes are searched every this many voxels (coarse pass). Default 4.
    pub plane_downsampling: u32,
    /// A single-part watertight mesh whose volume is within this fraction of its convex
    /// hull's is its own single piece, without VHACD (boxes, cylinders, ellipsoids...).
    /// Dimensionless. Default 0.001.
    pub convex_tolerance: f64,
}

impl Default for DecompositionParams {
    fn default() -> Self {
        Self {
            resolution: 64,
            concavity: 0.0025,
            max_pieces: 32,
            plane_downsampling: 4,
            convex_tolerance: 0.001,
        }
    }
}

impl DecompositionParams {
    /// The parry parameters these stand for (parry's defaults for everything not exposed).
    #[must_use]
    pub fn vhacd(&self) -> VHACDParameters {
        // parry splits ⌈log2 m⌉ + 1 rounds for `max_convex_hulls = m` and never merges, so it
        // can return up to 2^(⌈log2 m⌉ + 1) parts: half the wanted power of two bounds them.
        let rounded = 1 << self.max_pieces.max(4).ilog2();
        VHACDParameters {
            resolution: self.resolution,
            concavity: self.concavity,
            max_convex_hulls: rounded / 2,
            plane_downsampling: self.plane_downsampling,
            ..VHACDParameters::default()
        }
    }
}

/// The convex pieces of `mesh`, each a closed outward-facing hull. A convex mesh (see
/// [`DecompositionParams::convex_tolerance`]) is its own hull; anything else goes through
/// VHACD, whose pieces are the hulls of the mesh's surface clipped to each voxel part.
///
/// VHACD costs grow with `resolution³`; cache the result ([`DecompositionCache`]).
///
/// [`DecompositionCache`]: super::DecompositionCache
pub fn decompose(mesh: &Mesh, params: &DecompositionParams) -> Result<Vec<Mesh>> {
    check(mesh).map_err(ObjectError::Degenerate)?;
    let hull = Mesh::hull_of(&mesh.vertices)?;
    let single_closed_part = mesh.is_watertight() && Solid::new(mesh)?.part_count() == 1;
    if single_closed_part && mesh.signed_volume() >= (1.0 - params.convex_tolerance) * hull.signed_volume() {
        return Ok(vec![hull]);
    }

    let points: Vec<_> = mesh.vertices.iter().map(point_to_glam).collect();
    let vhacd = VHACD::decompose(&params.vhacd(), &points, &mesh.faces, true);
    let mut pieces = Vec::new();
    for (part_points, _) in vhacd.compute_exact_convex_hulls(&points, &mesh.faces) {
        // A part whose clipped surface is flat or empty has no hull; its neighbours cover it.
        if part_points.len() < 4 {
            continue;
        }
        let part_points: Vec<_> = part_points.into_iter().map(point_from_glam).collect();
        // A sliver hull (zero volume to rounding) is dropped by the same check every reader
        // of the pieces applies, so what is cached is what the cache reads back.
        match Mesh::hull_of(&part_points) {
            Ok(piece) if check(&piece).is_ok() => pieces.push(piece),
            Ok(_) => tracing::debug!("dropping a degenerate convex piece"),
            Err(e) => tracing::warn!(error = %e, "dropping a convex piece parry could not hull"),
        }
    }
    if pieces.is_empty() { Ok(vec![hull]) } else { Ok(pieces) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_documented() {
        let p = DecompositionParams::default();
        assert_eq!((p.resolution, p.concavity, p.max_pieces), (64, 0.0025, 32));
        assert_eq!((p.plane_downsampling, p.convex_tolerance), (4, 0.001));
        assert_eq!(p.vhacd().max_convex_hulls, 16);
        let with = |max_pieces| DecompositionParams { max_pieces, ..p.clone() }.vhacd().max_convex_hulls;
        assert_eq!([with(1), with(4), with(7), with(31), with(32)], [2, 2, 2, 8, 16]);
    }
}
