//! PointNet++ (Qi et al. 2017), single-scale grouping: set-abstraction levels (farthest point
//! sampling of centroids, a ball query of neighbours, a shared MLP on each neighbour's offset
//! and features, max-pool), then one global level and a head, to one feature per cloud.
//!
//! The grouping ([`Grouping`]: which points are centroids, which their neighbours) is plain
//! index work on the CPU, done per cloud in parallel before the network's tensors are built.

use candle_core::{Device, Tensor};
use nalgebra::Point3;
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unidex_common::objects::farthest_point_sampling;

use super::{Mlp, Params};
use crate::ProposerError;

/// One set-abstraction level.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetAbstractionParams {
    /// Centroids, as a share of the cloud's points.
    pub share: f32,
    /// Ball-query radius (m).
    pub radius: f32,
    /// Neighbours gathered per centroid (the ball's first ones; padded by repeating the first
    /// where the ball holds fewer).
    pub neighbours: usize,
    /// Shared MLP widths after the input (3 offset coordinates plus the level's features).
    pub widths: Vec<usize>,
}

/// The encoder's shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointNet2Params {
    /// Points per input cloud.
    pub points: usize,
    /// The set-abstraction levels, finest first.
    pub levels: Vec<SetAbstractionParams>,
    /// The global level's MLP widths (its input: each last centroid's position and features).
    pub global: Vec<usize>,
    /// The head after the global max-pool; its last width is the feature size.
    pub head: Vec<usize>,
}

impl PointNet2Params {
    /// GraspIPDF's encoder in the reference: 1024 points; SA 0.5 / r 0.1 [64, 64, 128];
    /// SA 0.25 / r 0.2 [128, 128, 256]; global [256, 512, 1024]; head 512 → 256 → 128. The
    /// neighbour counts (32, 64) are PointNet++'s single-scale ones.
    #[must_use]
    pub fn paper() -> Self {
        Self {
            points: 1024,
            levels: vec![
                SetAbstractionParams { share: 0.5, radius: 0.1, neighbours: 32, widths: vec![64, 64, 128] },
                SetAbstractionParams {
                    share: 0.25,
                    radius: 0.2,
                    neighbours: 64,
                    widths: vec![128, 128, 256],
                },
            ],
            global: vec![256, 512, 1024],
            head: vec![512, 256, 128],
        }
    }

    /// The reference's encoder at half the points and half the widths: what two CPU cores
    /// train in minutes rather than days.
    #[must_use]
    pub fn cpu() -> Self {
        Self {
            points: 512,
            levels: vec![
                SetAbstractionParams { share: 0.5, radius: 0.1, neighbours: 16, widths: vec![32, 32, 64] },
                SetAbstractionParams { share: 0.25, radius: 0.2, neighbours: 32, widths: vec![64, 64, 128] },
            ],
            global: vec![128, 256, 512],
            head: vec![256, 128],
        }
    }

    /// A small encoder for tests.
    #[must_use]
    pub fn smoke() -> Self {
        Self {
            points: 128,
            levels: vec![
                SetAbstractionParams { share: 0.25, radius: 0.05, neighbours: 8, widths: vec![16, 32] },
                SetAbstractionParams { share: 0.0625, radius: 0.12, neighbours: 8, widths: vec![32, 64] },
            ],
            global: vec![64, 128],
            head: vec![64],
        }
    }

    /// The feature size.
    #[must_use]
    pub fn feature(&self) -> usize {
        self.head.last().or(self.global.last()).copied().unwrap_or(0)
    }

    /// Centroids of each level.
    #[must_use]
    pub fn centroids(&self) -> Vec<usize> {
        self.levels.iter().map(|l| ((l.share * self.points as f32).round() as usize).max(1)).collect()
    }

    /// Refuses sizes the network cannot be built with, naming the field.
    pub fn check(&self) -> Result<(), ProposerError> {
        let bad = |what: &'static str, problem: String| Err(ProposerError::InvalidParams { what, problem });
        if self.points == 0 {
            return bad("encoder.points", "must be at least 1".into());
        }
        let mut previous = self.points;
        for (level, count) in self.levels.iter().zip(self.centroids()) {
            if count > previous
                || !level.radius.is_finite()
                || level.radius <= 0.0
                || level.neighbours == 0
                || level.widths.is_empty()
            {
                return bad(
                    "encoder.levels",
                    format!(
                        "a level needs 1..={previous} centroids, a positive radius, neighbours and widths: {level:?}"
                    ),
                );
            }
            previous = count;
        }
        if self.global.is_empty() {
            return bad("encoder.global", "needs at least one width".into());
        }
        Ok(())
    }
}

/// The centroids and neighbours of one cloud at every level, as indices into the level
/// before (the cloud itself for the first).
#[derive(Clone, Debug, PartialEq)]
pub struct Grouping {
    levels: Vec<(Vec<u32>, Vec<u32>)>,
}

impl Grouping {
    /// The grouping of `points` (exactly `params.points` of them).
    pub fn new(points: &[Point3<f32>], params: &PointNet2Params) -> Result<Self, ProposerError> {
        if points.len() != params.points {
            return Err(ProposerError::InvalidParams {
                what: "encoder.points",
                problem: format!(
                    "the encoder takes {} points, the cloud has {}",
                    params.points,
                    points.len()
                ),
            });
        }
        let mut current = points.to_vec();
        let mut levels = Vec::with_capacity(params.levels.len());
        for (level, count) in params.levels.iter().zip(params.centroids()) {
            let centroids = farthest_point_sampling(&current, count);
            let r2 = level.radius * level.radius;
            let mut neighbours = Vec::with_capacity(count * level.neighbours);
            for &c in &centroids {
                let start = neighbours.len();
                let centre = current[c];
                neighbours.extend(
                    (0..current.len() as u32)
                        .filter(|&i| (current[i as usize] - centre).norm_squared() <= r2)
                        .take(level.neighbours),
                );
                // The centroid is in its own ball unless its coordinates are not finite.
                let Some(&first) = neighbours.get(start) else {
                    return Err(ProposerError::NonFiniteOutput {
                        what: "the cloud's points",
                        problem: format!("point {c} is in no ball of radius {}", level.radius),
                    });
                };
                neighbours.resize(start + level.neighbours, first);
            }
            current = centroids.iter().map(|&c| current[c]).collect();
            levels.push((centroids.into_iter().map(|c| c as u32).collect(), neighbours));
        }
        Ok(Self { levels })
    }
}

/// The encoder's layers.
#[derive(Clone, Debug)]
pub struct PointNet2 {
    params: PointNet2Params,
    levels: Vec<Mlp>,
    global: Mlp,
    head: Mlp,
}

impl PointNet2 {
    /// Registers the encoder's tensors under `{prefix}.sa{l}`, `{prefix}.global`, `{prefix}.head`.
    pub fn new(
        store: &mut Params,
        prefix: &str,
        params: &PointNet2Params,
        rng: &mut impl Rng,
    ) -> Result<Self, ProposerError> {
        params.check()?;
        let mut features = 0;
        let mut levels = Vec::with_capacity(params.levels.len());
        for (l, level) in params.levels.iter().enumerate() {
            let widths: Vec<usize> =
                std::iter::once(3 + features).chain(level.widths.iter().copied()).collect();
            levels.push(Mlp::new(store, &format!("{prefix}.sa{l}"), &widths, true, rng)?);
            features = *widths.last().expect("a level has widths");
        }
        let global: Vec<usize> = std::iter::once(3 + features).chain(params.global.iter().copied()).collect();
        let head: Vec<usize> =
            std::iter::once(*global.last().expect("checked")).chain(params.head.iter().copied()).collect();
        Ok(Self {
            params: params.clone(),
            levels,
            global: Mlp::new(store, &format!("{prefix}.global"), &global, true, rng)?,
            head: Mlp::new(store, &format!("{prefix}.head"), &head, true, rng)?,
        })
    }

    /// One feature per cloud, `[B, feature]`; every cloud has the encoder's `points`.
    pub fn forward(&self, clouds: &[Vec<Point3<f32>>]) -> Result<Tensor, ProposerError> {
        let groupings =
            clouds.par_iter().map(|c| Grouping::new(c, &self.params)).collect::<Result<Vec<_>, _>>()?;
        let groupings: Vec<&Grouping> = groupings.iter().collect();
        let xyz = stack(clouds)?;
        let batch = groupings.len();
        let mut points = xyz.clone();
        let mut features: Option<Tensor> = None;
        let mut previous = self.params.points;
        for (l, (mlp, level)) in self.levels.iter().zip(&self.params.levels).enumerate() {
            let (centroids, neighbours) =
                (gather(&groupings, l, 0, previous), gather(&groupings, l, 1, previous));
            let count = centroids.len() / batch;
            let k = level.neighbours;
            let centroids = Tensor::from_vec(centroids, batch * count, &Device::Cpu)?;
            let neighbours = Tensor::from_vec(neighbours, batch * count * k, &Device::Cpu)?;
            let centres = points.index_select(&centroids, 0)?;
            let offsets = points
                .index_select(&neighbours, 0)?
                .reshape((batch * count, k, 3))?
                .broadcast_sub(&centres.unsqueeze(1)?)?;
            let input = match &features {
                None => offsets,
                Some(f) => {
                    let c = f.dim(1)?;
                    Tensor::cat(
                        &[offsets, f.index_select(&neighbours, 0)?.reshape((batch * count, k, c))?],
                        2,
                    )?
                }
            };
            let width = input.dim(2)?;
            let out = mlp.forward(&input.reshape((batch * count * k, width))?)?;
            let c = out.dim(1)?;
            features = Some(out.reshape((batch * count, k, c))?.max(1)?);
            points = centres;
            previous = count;
        }
        let input = match features {
            None => points,
            Some(f) => Tensor::cat(&[points, f], 1)?,
        };
        let out = self.global.forward(&input)?;
        let c = out.dim(1)?;
        let pooled = out.reshape((batch, previous, c))?.max(1)?;
        self.head.forward(&pooled)
    }
}

/// The clouds' points stacked, `[Σ points, 3]`.
pub fn stack(clouds: &[Vec<Point3<f32>>]) -> Result<Tensor, ProposerError> {
    let xyz: Vec<f32> = clouds.iter().flat_map(|c| c.iter().flat_map(|p| [p.x, p.y, p.z])).collect();
    let rows = xyz.len() / 3;
    Ok(Tensor::from_vec(xyz, (rows, 3), &Device::Cpu)?)
}

/// Level `l`'s centroid (`which` 0) or neighbour (1) indices of every cloud, offset into the
/// stacked points of the level before (`previous` points a cloud).
fn gather(groupings: &[&Grouping], l: usize, which: usize, previous: usize) -> Vec<u32> {
    groupings
        .iter()
        .enumerate()
        .flat_map(|(b, g)| {
            let level = &g.levels[l];
            let indices = if which == 0 { &level.0 } else { &level.1 };
            indices.iter().map(move |&i| i + (b * previous) as u32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn cloud(n: usize, seed: u64) -> Vec<Point3<f32>> {
        let rng = &mut ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(0.0..0.1),
                )
            })
            .collect()
    }

    #[test]
    fn the_ball_query_keeps_neighbours_within_the_radius_and_pads_with_the_first() {
        let params = PointNet2Params::smoke();
        let points = cloud(params.points, 1);
        let g = Grouping::new(&points, &params).unwrap();
        let (centroids, neighbours) = &g.levels[0];
        let k = params.levels[0].neighbours;
        assert_eq!(centroids.len(), params.centroids()[0]);
        for (c, ball) in centroids.iter().zip(neighbours.chunks(k)) {
            for &n in ball {
                let d = (points[n as usize] - points[*c as usize]).norm();
                assert!(d <= params.levels[0].radius + 1e-6, "neighbour {d} m away");
            }
        }
        let short = Grouping::new(&points[..10], &params);
        assert!(short.unwrap_err().to_string().contains("takes 128 points"));
    }

    /// Clouds in a batch do not see each other.
    #[test]
    fn features_are_per_cloud() {
        let params = PointNet2Params::smoke();
        let mut store = Params::new();
        let net = PointNet2::new(&mut store, "enc", &params, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
        let (a, b) = (cloud(params.points, 3), cloud(params.points, 4));
        let both: Vec<Vec<f32>> = net.forward(&[a, b.clone()]).unwrap().to_vec2().unwrap();
        let alone: Vec<Vec<f32>> = net.forward(&[b]).unwrap().to_vec2().unwrap();
        assert_eq!(both[0].len(), params.feature());
        for (x, y) in both[1].iter().zip(&alone[0]) {
            assert!((x - y).abs() < 1e-5);
        }
    }

    #[test]
    fn every_tensor_gets_a_gradient() {
        let params = PointNet2Params::smoke();
        let mut store = Params::new();
        let net = PointNet2::new(&mut store, "enc", &params, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        let a = cloud(params.points, 6);
        let out = net.forward(&[a]).unwrap();
        let grads = out.sum_all().unwrap().backward().unwrap();
        let names: Vec<&str> = store.layout().specs().iter().map(|s| s.name.as_str()).collect();
        assert!(names.contains(&"enc.sa0.0.weight") && names.contains(&"enc.head.0.bias"), "{names:?}");
        let mut adam = unidex_common::optim::Adam::new(store.len(), 0.9, 0.999, 1e-8);
        let norm = store.adam_step(&mut adam, &grads, 1e-3, 0.0).unwrap();
        assert!(norm > 0.0 && norm.is_finite());
    }
}
