//! The convex hull of a wrench set in six dimensions, by quickhull (Barber, Dobkin & Huhdanpaa
//! 1996, the algorithm behind Qhull and `scipy.spatial.ConvexHull`).
//!
//! Q1 needs only the facets' hyperplanes, so facets stay simplices: a facet that Qhull would
//! merge out of coplanar simplices is kept here as those simplices, all on one hyperplane. A
//! point within [`HullParams::tolerance`] of a facet's hyperplane counts as on it, never as
//! beyond it: friction-cone wrenches are degenerate by construction (the edges of one cone lie
//! in a 2-D plane of wrench space), and a new facet is only ever built from a point clearly
//! beyond the old one, so no facet is spanned by nearly dependent points.

use std::collections::HashMap;

use nalgebra::{Matrix6, Vector6};

/// The dimension of wrench space.
const DIM: usize = 6;

/// A point of wrench space.
pub(super) type Point = Vector6<f64>;

/// How close to a hyperplane a point counts as on it, relative to the set's largest
/// coordinate: many times f64's rounding of a six-term dot product, far below any quality
/// that means something.
const TOLERANCE: f64 = 1e-11;

/// A facet's hyperplane `normal · x = offset`, `normal` a unit vector pointing out of the hull:
/// the hull lies where `normal · x ≤ offset`, and `offset` is the origin's distance to the
/// hyperplane, positive when the origin is on the inner side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Plane {
    /// Outward unit normal.
    pub normal: Point,
    /// Signed distance of the hyperplane from the origin along `normal`.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` beyond the hyperplane (negative on the hull's side).
    fn distance(&self, p: &Point) -> f64 {
        self.normal.dot(p) - self.offset
    }
}

/// The convex hull of a point set in six dimensions.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Hull {
    /// The points span less than six dimensions (to [`TOLERANCE`]): the hull has no interior.
    Flat,
    /// The hull's facets, each a simplex of six of the points, by its hyperplane.
    Full(Vec<Plane>),
}

/// Why a hull could not be built: a facet whose hyperplane came out singular, which the
/// tolerance rules out for any finite input; the message names the facet.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub(super) struct HullError(String);

/// One simplicial facet while the hull grows.
struct Facet {
    /// Indices of its six points.
    vertices: [usize; DIM],
    /// `neighbors[k]`: the facet across the ridge made of every vertex but `vertices[k]`.
    neighbors: [usize; DIM],
    plane: Plane,
    /// Points beyond this facet's hyperplane not yet in the hull, each counted on one facet.
    outside: Vec<usize>,
    /// Replaced by newer facets.
    dead: bool,
}

/// The convex hull of `points`, which must be finite.
pub(super) fn convex_hull(points: &[Point]) -> Result<Hull, HullError> {
    let scale = points.iter().map(Point::amax).fold(1.0, f64::max);
    let tol = TOLERANCE * scale;
    let Some(simplex) = initial_simplex(points, tol) else { return Ok(Hull::Flat) };
    // Inside every facet from the first simplex on: the hull only grows.
    let interior = simplex.iter().map(|&i| points[i]).sum::<Point>() / (DIM + 1) as f64;
    let mut builder = Builder { points, interior, tol, facets: Vec::new() };

    // The simplex's facet `k` leaves out its vertex `k`, so the ridge of facet `i` that leaves
    // out vertex `k` is shared with facet `k`.
    for omit in 0..=DIM {
        let mut vertices = [0; DIM];
        let mut neighbors = [0; DIM];
        for (slot, corner) in (0..=DIM).filter(|&c| c != omit).enumerate() {
            vertices[slot] = simplex[corner];
            neighbors[slot] = corner;
        }
        builder.push(vertices, neighbors)?;
    }
    let rest: Vec<usize> = (0..points.len()).filter(|i| !simplex.contains(i)).collect();
    builder.assign(&rest, 0..=DIM);

    let mut pending: Vec<usize> = (0..=DIM).collect();
    while let Some(f) = pending.pop() {
        if builder.facets[f].dead || builder.facets[f].outside.is_empty() {
            continue;
        }
        let created = builder.add_furthest_point(f)?;
        pending.extend(created.filter(|&n| !builder.facets[n].outside.is_empty()));
    }
    Ok(Hull::Full(builder.facets.into_iter().filter(|f| !f.dead).map(|f| f.plane).collect()))
}

/// Seven points spanning six dimensions, picked greedily for volume (each the furthest from
/// the affine hull of those before it), or `None` when no seventh lies beyond `tol` of it.
fn initial_simplex(points: &[Point], tol: f64) -> Option<[usize; DIM + 1]> {
    let first = (0..points.len()).min_by(|&a, &b| points[a][0].total_cmp(&points[b][0]))?;
    let mut chosen = [first; DIM + 1];
    let mut basis: Vec<Point> = Vec::with_capacity(DIM);
    let residual = |basis: &[Point], p: &Point| {
        let mut r = p - points[first];
        // Twice, since one Gram–Schmidt pass loses orthogonality on nearly dependent sets.
        for _ in 0..2 {
            for b in basis {
                r -= b * b.dot(&r);
            }
        }
        r
    };
    for slot in &mut chosen[1..] {
        let (best, r) = (0..points.len())
            .map(|i| (i, residual(&basis, &points[i])))
            .max_by(|(_, a), (_, b)| a.norm().total_cmp(&b.norm()))?;
        if r.norm() <= tol {
            return None;
        }
        *slot = best;
        basis.push(r.normalize());
    }
    Some(chosen)
}

/// The facets so far, and what building them needs.
struct Builder<'a> {
    points: &'a [Point],
    interior: Point,
    tol: f64,
    facets: Vec<Facet>,
}

impl Builder<'_> {
    /// Adds the facet on `vertices`, oriented away from the interior point.
    fn push(&mut self, vertices: [usize; DIM], neighbors: [usize; DIM]) -> Result<usize, HullError> {
        let plane = self.plane(&vertices)?;
        self.facets.push(Facet { vertices, neighbors, plane, outside: Vec::new(), dead: false });
        Ok(self.facets.len() - 1)
    }

    /// The hyperplane through the points `vertices`, facing away from the interior point.
    fn plane(&self, vertices: &[usize; DIM]) -> Result<Plane, HullError> {
        let p = |k: usize| self.points[vertices[k]];
        // The normal `n` is orthogonal to the five edges from the first vertex; fixing its
        // component along the way out, `(p₀ − interior) · n = 1`, makes it one linear system
        // whose solution already faces outwards.
        let outwards = p(0) - self.interior;
        let system = Matrix6::from_fn(|r, c| if r + 1 < DIM { p(r + 1)[c] - p(0)[c] } else { outwards[c] });
        let singular = || HullError(format!("the facet on points {vertices:?} is degenerate"));
        let normal = system
            .full_piv_lu()
            .solve(&Point::from_fn(|r, _| f64::from(r + 1 == DIM)))
            .ok_or_else(singular)?;
        let normal = normal.try_normalize(0.0).ok_or_else(singular)?;
        let offset = (0..DIM).map(|k| normal.dot(&p(k))).sum::<f64>() / DIM as f64;
        // Also refuses NaN: the interior point must lie clearly inside.
        if (offset - normal.dot(&self.interior)).partial_cmp(&self.tol) != Some(std::cmp::Ordering::Greater) {
            return Err(singular());
        }
        Ok(Plane { normal, offset })
    }

    /// Puts each of `candidates` in the outside set of the facet among `facets` it lies
    /// furthest beyond; one beyond none is inside the hull (or on it) and is dropped.
    fn assign(&mut self, candidates: &[usize], facets: impl Iterator<Item = usize> + Clone) {
        for &i in candidates {
            let furthest = facets
                .clone()
                .map(|f| (f, self.facets[f].plane.distance(&self.points[i])))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((f, d)) = furthest
                && d > self.tol
            {
                self.facets[f].outside.push(i);
            }
        }
    }

    /// Adds the point of facet `start`'s outside set that lies furthest beyond it: every facet
    /// it sees dies, and a cone of new facets joins it to the horizon. Returns the new facets.
    fn add_furthest_point(&mut self, start: usize) -> Result<std::ops::Range<usize>, HullError> {
        let plane = self.facets[start].plane;
        let outside = &self.facets[start].outside;
        let apex = *outside
            .iter()
            .max_by(|&&a, &&b| plane.distance(&self.points[a]).total_cmp(&plane.distance(&self.points[b])))
            .expect("an outside set that is not empty");
        let p = self.points[apex];

        // The facets that see the apex form a connected patch around `start`; the horizon is
        // where a visible facet meets one that does not see it.
        let mut visible = vec![start];
        let mut seen: HashMap<usize, bool> = HashMap::from([(start, true)]);
        let mut horizon = Vec::new();
        let mut next = 0;
        while next < visible.len() {
            let f = visible[next];
            next += 1;
            for slot in 0..DIM {
                let g = self.facets[f].neighbors[slot];
                let sees = match seen.get(&g) {
                    Some(&sees) => sees,
                    None => {
                        let sees = self.facets[g].plane.distance(&p) > self.tol;
                        seen.insert(g, sees);
                        if sees {
                            visible.push(g);
                        }
                        sees
                    }
                };
                if !sees {
                    horizon.push((f, slot));
                }
            }
        }

        // Each horizon ridge with the apex in the place of the vertex it leaves out.
        let first = self.facets.len();
        let mut open_ridges: HashMap<[usize; DIM - 1], (usize, usize)> = HashMap::new();
        for &(f, slot) in &horizon {
            let mut vertices = self.facets[f].vertices;
            vertices[slot] = apex;
            let beyond = self.facets[f].neighbors[slot];
            let mut neighbors = [usize::MAX; DIM];
            neighbors[slot] = beyond;
            let new = self.push(vertices, neighbors)?;
            let back =
                self.facets[beyond].neighbors.iter().position(|&n| n == f).expect("neighbours are mutual");
            self.facets[beyond].neighbors[back] = new;
            // The other ridges of the new facet all hold the apex and are shared with the
            // new facet on the neighbouring horizon ridge.
            for other in (0..DIM).filter(|&s| s != slot) {
                let mut ridge = [0; DIM - 1];
                let kept = vertices.iter().enumerate().filter(|&(k, _)| k != other);
                for (r, (_, &v)) in ridge.iter_mut().zip(kept) {
                    *r = v;
                }
                ridge.sort_unstable();
                if let Some((mate, mate_slot)) = open_ridges.remove(&ridge) {
                    self.facets[new].neighbors[other] = mate;
                    self.facets[mate].neighbors[mate_slot] = new;
                } else {
                    open_ridges.insert(ridge, (new, other));
                }
            }
        }
        if !open_ridges.is_empty() {
            return Err(HullError(format!(
                "adding point {apex} left {} ridges unmatched",
                open_ridges.len()
            )));
        }

        let mut orphans = Vec::new();
        for &f in &visible {
            let facet = &mut self.facets[f];
            facet.dead = true;
            orphans.extend(facet.outside.drain(..).filter(|&i| i != apex));
        }
        let created = first..self.facets.len();
        self.assign(&orphans, created.clone());
        Ok(created)
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn planes(points: &[Point]) -> Vec<Plane> {
        match convex_hull(points).unwrap() {
            Hull::Full(planes) => planes,
            Hull::Flat => panic!("a full-dimensional set came out flat"),
        }
    }

    /// The distinct hyperplanes among `planes`.
    fn distinct(planes: &[Plane]) -> Vec<Plane> {
        let mut out: Vec<Plane> = Vec::new();
        for p in planes {
            if !out.iter().any(|q| (q.normal - p.normal).norm() < 1e-9 && (q.offset - p.offset).abs() < 1e-9)
            {
                out.push(*p);
            }
        }
        out
    }

    fn assert_contains(planes: &[Plane], points: &[Point]) {
        for p in points {
            for plane in planes {
                assert!(plane.distance(p) <= 1e-9, "{p} is {} beyond a facet", plane.distance(p));
            }
        }
    }

    #[test]
    fn the_hypercube_has_twelve_facet_planes_at_unit_distance() {
        // 64 corners, 32 on each facet: as degenerate as a hull gets.
        let corners: Vec<Point> = (0..64u32)
            .map(|bits| Point::from_fn(|i, _| if bits >> i & 1 == 1 { 1.0 } else { -1.0 }))
            .collect();
        let facets = planes(&corners);
        assert_contains(&facets, &corners);
        let distinct = distinct(&facets);
        assert_eq!(distinct.len(), 12);
        for p in &distinct {
            assert!((p.offset - 1.0).abs() < 1e-12);
            assert!((p.normal.amax() - 1.0).abs() < 1e-12, "an axis-aligned normal: {}", p.normal);
        }
    }

    #[test]
    fn the_cross_polytope_has_sixty_four_simplex_facets() {
        let mut vertices = Vec::new();
        for i in 0..DIM {
            for sign in [1.0, -1.0] {
                let mut v = Point::zeros();
                v[i] = sign;
                vertices.push(v);
            }
        }
        // An interior point and a duplicate change nothing.
        vertices.push(Point::repeat(0.1));
        vertices.push(vertices[3]);
        let facets = planes(&vertices);
        assert_eq!(facets.len(), 64);
        assert_contains(&facets, &vertices);
        for p in &facets {
            assert!((p.offset - 1.0 / 6f64.sqrt()).abs() < 1e-12, "{}", p.offset);
        }
    }

    #[test]
    fn random_points_lie_inside_every_facet_and_on_some() {
        let rng = &mut ChaCha8Rng::seed_from_u64(7);
        let points: Vec<Point> =
            (0..120).map(|_| Point::from_fn(|_, _| rng.random_range(-1.0..1.0))).collect();
        let facets = planes(&points);
        assert_contains(&facets, &points);
        // Every facet is supported by points of the set (six of them lie on it).
        for plane in &facets {
            let on = points.iter().filter(|p| plane.distance(p).abs() < 1e-9).count();
            assert!(on >= DIM, "a facet with {on} points on it");
        }
        // And every point that no facet has on it is strictly inside.
        let hull_vertices =
            points.iter().filter(|p| facets.iter().any(|f| f.distance(p).abs() < 1e-9)).count();
        assert!(hull_vertices > DIM && hull_vertices <= points.len());
    }

    #[test]
    fn sets_of_less_than_six_dimensions_are_flat() {
        let rng = &mut ChaCha8Rng::seed_from_u64(8);
        // In the hyperplane x₅ = 0.3, and in a 2-D plane.
        let slab: Vec<Point> = (0..40)
            .map(|_| {
                let mut p = Point::from_fn(|_, _| rng.random_range(-1.0..1.0));
                p[5] = 0.3;
                p
            })
            .collect();
        assert_eq!(convex_hull(&slab).unwrap(), Hull::Flat);
        let plane: Vec<Point> =
            (0..8).map(|k| Point::new(1.0, f64::from(k).cos(), f64::from(k).sin(), 0.0, 0.0, 0.0)).collect();
        assert_eq!(convex_hull(&plane).unwrap(), Hull::Flat);
        assert_eq!(convex_hull(&[]).unwrap(), Hull::Flat);
    }
}
