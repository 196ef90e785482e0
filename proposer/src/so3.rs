//! Rotations for the proposal models: the equivolumetric grid on SO(3) that GraspIPDF is
//! sampled and evaluated on, uniform random rotations, and the group's volume, which turns a
//! softmax over rotations into a density.
//!
//! The grid is the HEALPix-based one of Yershova et al. (2010) that IPDF uses: at level `L`,
//! the `12·4^L` HEALPix pixel centres of the sphere (`N_side = 2^L`) give the direction of the
//! rotated z axis, and `6·2^L` evenly spaced angles the turn about it, so `72·8^L` rotations
//! (level 2: 4608, the reference's). Every HEALPix pixel has the same area and the turns are
//! even, so each grid rotation stands for the same volume of SO(3).

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand::Rng;

/// The volume of SO(3) under the measure IPDF normalises by (π²): a density that is uniform
/// over the group is `1 / SO3_VOLUME` everywhere.
pub const SO3_VOLUME: f64 = PI * PI;

/// The number of rotations in the grid of `level`: `72·8^level`.
#[must_use]
pub const fn grid_size(level: u32) -> usize {
    72 * 8usize.pow(level)
}

/// The grid of `level` (see the module docs), as rotation matrices.
#[must_use]
pub fn equivolumetric_grid(level: u32) -> Vec<Rotation3<f32>> {
    let nside = 1usize << level;
    let turns = 6 * nside;
    let mut grid = Vec::with_capacity(grid_size(level));
    for (polar, azimuth) in healpix_centres(nside) {
        let tilt = Rotation3::from_axis_angle(&Vector3::z_axis(), azimuth)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), polar);
        for k in 0..turns {
            let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), TAU * k as f64 / turns as f64);
            grid.push(nalgebra::convert(tilt * turn));
        }
    }
    grid
}

/// The centres of the `12·nside²` HEALPix pixels as (polar angle θ from +z, azimuth φ), in the
/// ring ordering (Górski et al. 2005, §4); any ordering gives the same set.
#[must_use]
pub fn healpix_centres(nside: usize) -> Vec<(f64, f64)> {
    let npix = 12 * nside * nside;
    let polar_cap = 2 * nside * (nside - 1);
    let n = nside as f64;
    (0..npix)
        .map(|p| {
            if p < polar_cap {
                // North polar cap: ring i (from the pole) holds 4i pixels.
                let i = isqrt(1 + 2 * p).div_ceil(2);
                let j = p + 1 - 2 * i * (i - 1);
                let z = 1.0 - (i * i) as f64 / (3.0 * n * n);
                (z.acos(), (j as f64 - 0.5) * FRAC_PI_2 / i as f64)
            } else if p < npix - polar_cap {
                // Equatorial belt: 4·nside pixels a ring, every other ring shifted by half.
                let q = p - polar_cap;
                let i = q / (4 * nside) + nside;
                let j = q % (4 * nside) + 1;
                let shift = if (i + nside) % 2 == 1 { 1.0 } else { 0.5 };
                let z = (2.0 * n - i as f64) * 2.0 / (3.0 * n);
                (z.acos(), (j as f64 - shift) * PI / (2.0 * n))
            } else {
                // South polar cap, mirrored.
                let q = npix - p;
                let i = isqrt(2 * q - 1).div_ceil(2);
                let j = 4 * i + 1 - (q - 2 * i * (i - 1));
                let z = -1.0 + (i * i) as f64 / (3.0 * n * n);
                (z.acos(), (j as f64 - 0.5) * FRAC_PI_2 / i as f64)
            }
        })
        .collect()
}

/// A rotation drawn uniformly from SO(3) (Shoemake's subgroup algorithm).
pub fn uniform_rotation(rng: &mut impl Rng) -> Rotation3<f32> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = nalgebra::Quaternion::new(
        b * (TAU * u3).cos(),
        a * (TAU * u2).sin(),
        a * (TAU * u2).cos(),
        b * (TAU * u3).sin(),
    );
    nalgebra::convert(UnitQuaternion::from_quaternion(q).to_rotation_matrix())
}

/// The angle of the rotation between `a` and `b` (rad), in [0, π].
#[must_use]
pub fn angle_between(a: &Rotation3<f32>, b: &Rotation3<f32>) -> f32 {
    let cos = ((a.transpose() * b).matrix().trace() - 1.0) / 2.0;
    cos.clamp(-1.0, 1.0).acos()
}

fn isqrt(v: usize) -> usize {
    let mut r = (v as f64).sqrt() as usize;
    while r * r > v {
        r -= 1;
    }
    while (r + 1) * (r + 1) <= v {
        r += 1;
    }
    r
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn healpix_pixels_are_distinct_and_spread_evenly_in_height() {
        for nside in [1, 2, 4] {
            let centres = healpix_centres(nside);
            assert_eq!(centres.len(), 12 * nside * nside);
            let dirs: Vec<Vector3<f64>> = centres
                .iter()
                .map(|&(t, p)| Vector3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos()))
                .collect();
            let closest = closest_pair(&dirs);
            assert!(closest > 0.3 / nside as f64, "nside {nside}: two centres {closest} apart");
            // Equal areas: on the sphere, area is uniform in z, so the centres' heights are
            // uniform in [-1, 1] — mean 0, mean square 1/3.
            let n = dirs.len() as f64;
            let (mean, square) = dirs.iter().fold((0.0, 0.0), |(m, s), d| (m + d.z / n, s + d.z * d.z / n));
            assert!(mean.abs() < 1e-9 && (square - 1.0 / 3.0).abs() < 0.04, "{mean} {square}");
            let centroid = dirs.iter().sum::<Vector3<f64>>() / n;
            assert!(centroid.norm() < 1e-9);
        }
    }

    fn closest_pair(dirs: &[Vector3<f64>]) -> f64 {
        let mut best = f64::INFINITY;
        for (i, a) in dirs.iter().enumerate() {
            for b in &dirs[i + 1..] {
                best = best.min((a - b).norm());
            }
        }
        best
    }

    /// Uniform random rotations fall into the grid's cells (nearest grid rotation) about
    /// equally often: the grid is equivolumetric.
    #[test]
    fn the_grid_is_the_reference_size_and_its_cells_hold_equal_volumes() {
        assert_eq!(grid_size(2), 4608);
        let grid = equivolumetric_grid(1);
        assert_eq!(grid.len(), 576);
        for r in &grid {
            assert!((r.matrix().determinant() - 1.0).abs() < 1e-5);
        }
        let rng = &mut ChaCha8Rng::seed_from_u64(3);
        let draws = 200 * grid.len();
        let mut counts = vec![0usize; grid.len()];
        let mut farthest = 0.0f32;
        for _ in 0..draws {
            let r = uniform_rotation(rng);
            let (cell, angle) = grid
                .iter()
                .map(|g| angle_between(g, &r))
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            counts[cell] += 1;
            farthest = farthest.max(angle);
        }
        // Poisson noise on 200 a cell is ±14; cells of unequal volume would differ by far more.
        let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
        assert!(*lo > 130 && *hi < 280, "cell counts {lo}..{hi}");
        // Every rotation is near the grid: level 1 spacing is about 0.5 rad.
        assert!(farthest < 0.6, "a rotation {farthest} rad from the grid");
    }

    #[test]
    fn uniform_rotations_have_the_haar_angle_distribution() {
        // Under the Haar measure the rotation angle has density (1 − cos θ)/π, mean π/2 + 2/π.
        let rng = &mut ChaCha8Rng::seed_from_u64(5);
        let n = 20_000;
        let id = Rotation3::identity();
        let mean =
            (0..n).map(|_| f64::from(angle_between(&id, &uniform_rotation(rng)))).sum::<f64>() / f64::from(n);
        assert!((mean - (FRAC_PI_2 + 2.0 / PI)).abs() < 0.02, "mean angle {mean}");
    }
}
