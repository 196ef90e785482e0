//! The ε-metric Q1 (Ferrari & Canny 1992, as UniDexGrasp §C.3.1 relaxes it).
//!
//! Each contact pushes on the object with unit normal force and up to μ of friction: its
//! friction cone, approximated by `cone_edges` edge forces `n + μ(cos θ u + sin θ v)`. Each
//! edge force `f` at contact point `p` is the wrench `[f, λ (p − c) × f]` about the object
//! centre `c`, torques scaled by `λ` so that they weigh like forces on a hand-sized object.
//! Q1 is the radius of the largest ball about the origin of wrench space that fits inside the
//! convex hull of all these wrenches: the smallest disturbance, in its worst direction, that
//! the grasp can no longer resist. It is 0 when the origin is not inside the hull (some
//! wrench cannot be resisted at all), and set to 0 for a grasp that goes too deep into the
//! table or the object, where contact forces mean nothing.
//!
//! The hull is built by quickhull (`hull.rs`), the algorithm of Qhull behind
//! `scipy.spatial.ConvexHull`, which the paper's evaluation used; the tests hold it to
//! scipy's values on fixtures (`tests/fixtures/q1_scipy.json`).

use faer::Mat;
use nalgebra::{Point3, Unit, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::MetricError;
use super::hull::{Hull, convex_hull};

/// Wrench space has six dimensions: force and scaled torque.
const WRENCH_DIM: usize = 6;

/// Relative size of the wrenches' thinnest extent below which they count as flat: a
/// millionth of a millionth of their largest extent is rounding, not volume.
const FLAT: f64 = 1e-12;

/// How Q1 is measured (UniDexGrasp §C.3.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Q1Params {
    /// How far (m) from the object a link may be and still count as a contact: a predicted
    /// grasp never touches exactly, so exact contact is relaxed to this. Default 0.01.
    pub contact_distance: f64,
    /// Edges of the polyhedral friction cone at each contact. Default 8.
    pub cone_edges: usize,
    /// Coulomb friction coefficient μ (tangential over normal force). Default 1.
    pub friction: f64,
    /// Factor on torques (1/m) before they join forces in one wrench. Default 10.
    pub torque_scale: f64,
    /// A grasp whose hand reaches deeper than this (m) below the table gets Q1 = 0.
    /// Default 0.01.
    pub max_table_penetration: f64,
    /// A grasp that goes deeper than this (m) into the object gets Q1 = 0. Default 0.005.
    pub max_object_penetration: f64,
}

impl Default for Q1Params {
    fn default() -> Self {
        Self {
            contact_distance: 0.01,
            cone_edges: 8,
            friction: 1.0,
            torque_scale: 10.0,
            max_table_penetration: 0.01,
            max_object_penetration: 0.005,
        }
    }
}

impl Q1Params {
    /// Whether a grasp with these penetrations is valid, i.e. its Q1 counts: neither depth
    /// over its limit.
    #[must_use]
    pub fn admits(&self, penetration: &Penetration) -> bool {
        penetration.object <= self.max_object_penetration && penetration.table <= self.max_table_penetration
    }
}

/// Where the hand touches the object, in the frame of the object's centre given to [`q1`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// The contact point (m).
    pub point: Point3<f64>,
    /// Unit normal pointing into the object: the direction in which the hand pushes.
    pub normal: Unit<Vector3<f64>>,
}

/// How deep a grasp goes, the two figures that decide whether its Q1 counts
/// ([`Q1Params::admits`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Penetration {
    /// Deepest penetration of the object into the hand (m, ≥ 0).
    pub object: f64,
    /// Deepest penetration of the hand below the table (m, ≥ 0).
    pub table: f64,
}

/// Q1 of `contacts` with torques about `center` (UniDexGrasp §C.3.1): 0 for a grasp that
/// [`Q1Params::admits`] refuses, else the [`epsilon_quality`] of the [`contact_wrenches`].
///
/// ```
/// use nalgebra::{Point3, Unit, Vector3};
/// use unidex_common::metrics::{Contact, Penetration, Q1Params, q1};
///
/// // Three fingers 120° apart around a 5 cm ball, each pushing towards its centre.
/// let contacts: Vec<Contact> = (0..3)
///     .map(|k| {
///         let phi = std::f64::consts::TAU * f64::from(k) / 3.0;
///         let out = Vector3::new(phi.cos(), phi.sin(), 0.0);
///         Contact { point: Point3::from(out * 0.05), normal: Unit::new_normalize(-out) }
///     })
///     .collect();
/// let params = Q1Params::default();
/// let quality = q1(&contacts, &Point3::origin(), &Penetration::default(), &params)?;
/// assert!(quality > 0.1, "a force-closure grasp: {quality}");
/// let too_deep = Penetration { object: 0.006, table: 0.0 };
/// assert_eq!(q1(&contacts, &Point3::origin(), &too_deep, &params)?, 0.0);
/// # Ok::<(), unidex_common::metrics::MetricError>(())
/// ```
pub fn q1(
    contacts: &[Contact],
    center: &Point3<f64>,
    penetration: &Penetration,
    params: &Q1Params,
) -> Result<f64, MetricError> {
    // A NaN depth would pass both comparisons in `admits` and validate a broken grasp.
    for (index, depth) in [penetration.object, penetration.table].into_iter().enumerate() {
        if !depth.is_finite() {
            return Err(MetricError::Invalid { what: "penetration (object, table)", index });
        }
    }
    if !params.admits(penetration) {
        return Ok(0.0);
    }
    epsilon_quality(&contact_wrenches(contacts, center, params)?)
}

/// The friction-cone edge wrenches of `contacts` about `center`: `params.cone_edges` per
/// contact, contact by contact, each `[f, λ (p − c) × f]` with `f = n + μ(cos θ u + sin θ v)`.
pub fn contact_wrenches(
    contacts: &[Contact],
    center: &Point3<f64>,
    params: &Q1Params,
) -> Result<Vec<Vector6<f64>>, MetricError> {
    if !center.coords.iter().all(|c| c.is_finite()) {
        return Err(MetricError::Invalid { what: "object centre", index: 0 });
    }
    let mut wrenches = Vec::with_capacity(contacts.len() * params.cone_edges);
    for (index, c) in contacts.iter().enumerate() {
        let finite = c.point.coords.iter().chain(c.normal.iter()).all(|v| v.is_finite());
        if !finite {
            return Err(MetricError::Invalid { what: "contacts", index });
        }
        let n = c.normal.into_inner();
        let (u, v) = tangents(&n);
        let arm = (c.point - center) * params.torque_scale;
        for k in 0..params.cone_edges {
            let theta = std::f64::consts::TAU * k as f64 / params.cone_edges as f64;
            let f = n + (u * theta.cos() + v * theta.sin()) * params.friction;
            let torque = arm.cross(&f);
            wrenches.push(Vector6::new(f.x, f.y, f.z, torque.x, torque.y, torque.z));
        }
    }
    Ok(wrenches)
}

/// Whether `wrenches` span all six dimensions of wrench space (affinely): the smallest
/// singular value of the centred set is not negligible against the largest.
fn spans_wrench_space(wrenches: &[Vector6<f64>]) -> Result<bool, MetricError> {
    // A body in six dimensions needs at least seven points.
    if wrenches.len() <= WRENCH_DIM {
        return Ok(false);
    }
    let mean = wrenches.iter().sum::<Vector6<f64>>() / wrenches.len() as f64;
    let centred = Mat::from_fn(wrenches.len(), WRENCH_DIM, |i, j| wrenches[i][j] - mean[j]);
    let sigma = centred.singular_values().map_err(|_| MetricError::Hull {
        points: wrenches.len(),
        message: "the SVD of the wrench set did not converge".into(),
    })?;
    // Sorted in decreasing order; there are six since there are more rows than columns.
    Ok(sigma[WRENCH_DIM - 1] > FLAT * sigma[0])
}

/// An orthonormal tangent pair at a contact with unit normal `n`. The polygonal cone's turn
/// about the normal depends on this choice, so it is fixed by the normal alone: the first
/// tangent horizontal (x for a vertical normal), as in the paper's evaluation.
fn tangents(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let horizontal = Vector3::new(-n.y, n.x, 0.0);
    let u = if horizontal.norm() > 1e-8 { horizontal.normalize() } else { Vector3::x() };
    (u, u.cross(n))
}

/// The radius of the largest ball about the origin inside the convex hull of `wrenches`: the
/// distance from the origin to the nearest hull facet, or 0 when the origin is not inside
/// the hull (on a facet, outside, or the wrenches span less than six dimensions).
pub fn epsilon_quality(wrenches: &[Vector6<f64>]) -> Result<f64, MetricError> {
    if let Some(index) = wrenches.iter().position(|w| !w.iter().all(|v| v.is_finite())) {
        return Err(MetricError::Invalid { what: "wrenches", index });
    }
    // A flat set encloses no ball, whether flat exactly or to rounding.
    if !spans_wrench_space(wrenches)? {
        return Ok(0.0);
    }
    let hull = convex_hull(wrenches)
        .map_err(|e| MetricError::Hull { points: wrenches.len(), message: e.to_string() })?;
    let Hull::Full(facets) = hull else { return Ok(0.0) };
    // Each facet's offset is the origin's signed distance to it, positive inside.
    let radius = facets.iter().map(|f| f.offset).fold(f64::INFINITY, f64::min);
    Ok(radius.max(0.0))
}

#[cfg(test)]
mod tests {
    use nalgebra::Matrix6;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// Radius of the ball of the tests (m): a 10 cm ball, the size the hand grasps.
    const R: f64 = 0.05;

    /// A contact on the ball about the origin, in direction `dir`, pushing to the centre.
    fn on_ball(dir: Vector3<f64>) -> Contact {
        let out = dir.normalize();
        Contact { point: Point3::from(out * R), normal: Unit::new_normalize(-out) }
    }

    fn equatorial_three() -> Vec<Contact> {
        (0..3)
            .map(|k| {
                let phi = std::f64::consts::TAU * f64::from(k) / 3.0;
                on_ball(Vector3::new(phi.cos(), phi.sin(), 0.0))
            })
            .collect()
    }

    fn tetrahedral_four() -> Vec<Contact> {
        [[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]
            .into_iter()
            .map(|d| on_ball(Vector3::from(d)))
            .collect()
    }

    /// The wrenches of §C.3.1 written out again from the formula, with the tangent pair
    /// built by hand, so that [`contact_wrenches`] is checked rather than reused.
    fn wrenches_by_formula(contacts: &[Contact]) -> Vec<Vector6<f64>> {
        let mut out = Vec::new();
        for c in contacts {
            let n = c.normal.into_inner();
            let u = if n.x.abs() + n.y.abs() > 1e-8 {
                Vector3::new(-n.y, n.x, 0.0) / n.xy().norm()
            } else {
                Vector3::x()
            };
            let v = u.cross(&n);
            for k in 0..8 {
                let theta = f64::from(k) * std::f64::consts::FRAC_PI_4;
                let f = n + u * theta.cos() + v * theta.sin(); // μ = 1
                let t = (c.point.coords * 10.0).cross(&f); // λ = 10, centre at the origin
                out.push(Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z));
            }
        }
        out
    }

    /// Calls `visit` with every `k`-subset of `0..n`, in lexicographic order.
    fn for_each_subset(n: usize, k: usize, mut visit: impl FnMut(&[usize])) {
        let mut idx: Vec<usize> = (0..k).collect();
        loop {
            visit(&idx);
            let Some(i) = (0..k).rev().find(|&i| idx[i] < n - k + i) else { return };
            idx[i] += 1;
            for j in i + 1..k {
                idx[j] = idx[j - 1] + 1;
            }
        }
    }

    /// The distance from the origin to the boundary of the hull of `w`, by brute force and
    /// without a hull, for an origin strictly inside. Six linearly independent wrenches span
    /// one hyperplane `a · x = 1` (`a = W⁻¹ 1`); when no wrench lies beyond it, it supports
    /// the hull at distance `1 / |a|`. Every facet of a full-dimensional hull holds six such
    /// wrenches, and no supporting hyperplane is nearer than the nearest facet, so the least
    /// of these distances is the radius of the largest inscribed ball about the origin.
    fn facet_enumeration_radius(w: &[Vector6<f64>]) -> f64 {
        let mut best = f64::INFINITY;
        for_each_subset(w.len(), 6, |s| {
            let m = Matrix6::from_fn(|r, c| w[s[r]][c]);
            let lu = m.lu();
            // Skip sets that are (numerically) dependent: their "hyperplane" is noise.
            let scale: f64 = s.iter().map(|&i| w[i].norm()).product();
            if lu.determinant().abs() <= 1e-9 * scale {
                return;
            }
            let Some(a) = lu.solve(&Vector6::repeat(1.0)) else { return };
            if w.iter().all(|wi| a.dot(wi) <= 1.0 + 1e-9) {
                best = best.min(1.0 / a.norm());
            }
        });
        best
    }

    /// `min_u max_i u · w_i` over random unit directions `u`: each term bounds the inscribed
    /// radius from above, so it checks the brute-force value from the other side.
    fn support_upper_bound(w: &[Vector6<f64>], directions: usize) -> f64 {
        let rng = &mut ChaCha8Rng::seed_from_u64(3);
        (0..directions)
            .map(|_| {
                let u = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0f64)).normalize();
                w.iter().map(|wi| u.dot(wi)).fold(f64::NEG_INFINITY, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn q1_of(contacts: &[Contact]) -> f64 {
        q1(contacts, &Point3::origin(), &Penetration::default(), &Q1Params::default()).unwrap()
    }

    #[test]
    fn default_is_documented() {
        let p = Q1Params::default();
        assert_eq!(p.contact_distance, 0.01);
        assert_eq!(p.cone_edges, 8);
        assert_eq!(p.friction, 1.0);
        assert_eq!(p.torque_scale, 10.0);
        assert_eq!(p.max_table_penetration, 0.01);
        assert_eq!(p.max_object_penetration, 0.005);
    }

    #[test]
    fn wrenches_follow_the_formula() {
        for contacts in [equatorial_three(), tetrahedral_four()] {
            let ours = contact_wrenches(&contacts, &Point3::origin(), &Q1Params::default()).unwrap();
            let expected = wrenches_by_formula(&contacts);
            assert_eq!(ours.len(), expected.len());
            for (a, b) in ours.iter().zip(&expected) {
                assert!((a - b).norm() < 1e-12, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn q1_on_a_ball_matches_brute_force_facet_enumeration() {
        for (name, contacts) in
            [("three equatorial", equatorial_three()), ("tetrahedral", tetrahedral_four())]
        {
            let w = wrenches_by_formula(&contacts);
            let exact = facet_enumeration_radius(&w);
            let upper = support_upper_bound(&w, 20_000);
            assert!(exact.is_finite() && exact > 0.0, "{name}: no supporting facet found");
            assert!(exact <= upper + 1e-12, "{name}: {exact} above the support bound {upper}");
            let ours = q1_of(&contacts);
            println!("{name}: Q1 {ours:.6}, facet enumeration {exact:.6}, support bound {upper:.6}");
            assert!((ours - exact).abs() < 1e-9, "{name}: the hull gives {ours}, brute force {exact}");
        }
    }

    #[test]
    fn q1_is_zero_with_the_origin_outside_or_on_the_hull() {
        // Three fingers on the top cap, 20° from the pole: every cone edge leans at most
        // 20° + 45° from straight down, so every force has a negative z component and the
        // plane f_z = 0 separates the origin from the hull.
        let cap: Vec<Contact> = (0..3)
            .map(|k| {
                let phi = std::f64::consts::TAU * f64::from(k) / 3.0;
                let polar = 20f64.to_radians();
                on_ball(Vector3::new(polar.sin() * phi.cos(), polar.sin() * phi.sin(), polar.cos()))
            })
            .collect();
        let w = contact_wrenches(&cap, &Point3::origin(), &Q1Params::default()).unwrap();
        assert!(w.iter().all(|w| w[2] < 0.0));
        assert_eq!(q1_of(&cap), 0.0);
        // One contact: its eight wrenches span a plane in wrench space (a flat hull).
        assert_eq!(q1_of(&equatorial_three()[..1]), 0.0);
        // Two opposite contacts cannot resist a twist about the line through them: every
        // wrench has zero torque about that axis, the hull is flat and the origin on it.
        assert_eq!(q1_of(&[on_ball(Vector3::x()), on_ball(-Vector3::x())]), 0.0);
        assert_eq!(q1_of(&[]), 0.0);
    }

    #[test]
    fn deep_grasps_are_gated_to_zero() {
        let contacts = equatorial_three();
        let params = Q1Params::default();
        let free = q1_of(&contacts);
        assert!(free > 0.0);
        let with = |object, table| q1(&contacts, &Point3::origin(), &Penetration { object, table }, &params);
        // The limits themselves still count (the paper's "more than"); past them, zero.
        assert_eq!(with(0.005, 0.01).unwrap(), free);
        assert_eq!(with(0.0051, 0.0).unwrap(), 0.0);
        assert_eq!(with(0.0, 0.0101).unwrap(), 0.0);
        assert!(matches!(with(f64::NAN, 0.0), Err(MetricError::Invalid { index: 0, .. })));
    }

    #[test]
    fn broken_contacts_are_refused() {
        let mut contacts = equatorial_three();
        contacts[2].point.y = f64::NAN;
        let err = q1(&contacts, &Point3::origin(), &Penetration::default(), &Q1Params::default());
        assert!(matches!(err, Err(MetricError::Invalid { what: "contacts", index: 2 })), "{err:?}");
    }
}
