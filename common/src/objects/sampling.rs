//! Surface point clouds with normals: the object observation of the policy and the proposal
//! models.

use nalgebra::{Point3, Vector3};
use rand::distr::Distribution;
use rand::distr::weighted::WeightedIndex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::check::check;
use super::error::{Degeneracy, ObjectError, Result};
use super::mesh::Mesh;
use super::solid::Solid;

/// How surface point clouds are drawn.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SamplingParams {
    /// Points per cloud. Default 2048, as in UniDexGrasp.
    pub points: usize,
    /// Area-weighted candidates drawn per output point before farthest point sampling thins
    /// them to `points`: more spreads the points more evenly, at linear cost. Default 8.
    pub oversampling: usize,
}

impl Default for SamplingParams {
    fn default() -> Self {
        Self { points: 2048, oversampling: 8 }
    }
}

/// Points on a surface with the outward unit normal at each.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud {
    /// Positions, on the surface.
    pub points: Vec<Point3<f32>>,
    /// Outward unit normals, one per point.
    pub normals: Vec<Vector3<f32>>,
}

/// `params.points` points spread over the surface of `mesh`: area-weighted uniform samples,
/// thinned by farthest point sampling so the cloud covers thin parts and large faces alike.
/// Deterministic for a `seed`.
///
/// On a union of parts (the mug), samples buried inside another part are dropped: the cloud
/// is of the union's outer surface. Fewer points come back only if the surface yields fewer
/// candidates than asked.
pub fn sample_surface(mesh: &Mesh, params: &SamplingParams, seed: u64) -> Result<PointCloud> {
    check(mesh).map_err(ObjectError::Degenerate)?;
    let rng = &mut ChaCha8Rng::seed_from_u64(seed);
    let areas: Vec<f32> = (0..mesh.faces.len()).map(|i| mesh.face_cross(i).norm()).collect();
    let faces = WeightedIndex::new(&areas).map_err(|_| ObjectError::Degenerate(Degeneracy::ZeroArea))?;
    let solid = Solid::new(mesh)?;
    let compound = solid.part_count() > 1;

    let wanted = params.points * params.oversampling.max(1);
    let mut candidates = PointCloud::default();
    // Buried samples are rare (a handle's ends in a wall); the attempt cap only guards a
    // pathological mesh that is almost all buried.
    for _ in 0..wanted * 4 {
        if candidates.points.len() == wanted {
            break;
        }
        let face = faces.sample(rng);
        let [a, b, c] = mesh.triangle(face);
        // Uniform in the triangle: fold the unit square onto it.
        let (mut u, mut v) = (rng.random::<f32>(), rng.random::<f32>());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let p = a + (b - a) * u + (c - a) * v;
        if compound && solid.contains_outside_part(&p, solid.part_of_face(face)) {
            continue;
        }
        candidates.points.push(p);
        candidates.normals.push(mesh.face_cross(face).normalize());
    }

    let keep = farthest_point_sampling(&candidates.points, params.points);
    Ok(PointCloud {
        points: keep.iter().map(|&i| candidates.points[i]).collect(),
        normals: keep.iter().map(|&i| candidates.normals[i]).collect(),
    })
}

/// Indices of `count` of `points` chosen greedily, each the farthest from those already
/// chosen, starting from the first point. All indices when there are no more than `count`.
#[must_use]
pub fn farthest_point_sampling(points: &[Point3<f32>], count: usize) -> Vec<usize> {
    if points.len() <= count {
        return (0..points.len()).collect();
    }
    let mut chosen = Vec::with_capacity(count);
    let mut nearest = vec![f32::INFINITY; points.len()];
    let mut next = 0;
    for _ in 0..count {
        chosen.push(next);
        let c = points[next];
        let mut best = (0, f32::NEG_INFINITY);
        for (i, (p, d)) in points.iter().zip(nearest.iter_mut()).enumerate() {
            *d = d.min((p - c).norm_squared());
            if *d > best.1 {
                best = (i, *d);
            }
        }
        next = best.0;
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_documented() {
        let p = SamplingParams::default();
        assert_eq!((p.points, p.oversampling), (2048, 8));
    }

    #[test]
    fn fps_picks_the_extremes_of_a_line_first() {
        let pts: Vec<_> = (0..=10).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        let idx = farthest_point_sampling(&pts, 3);
        assert_eq!(idx, vec![0, 10, 5]);
        assert_eq!(farthest_point_sampling(&pts[..2], 5), vec![0, 1]);
    }
}
