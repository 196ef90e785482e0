//! A reverse curriculum over where episodes start (Florensa et al. 2017, "Reverse Curriculum
//! Generation for Reinforcement Learning"): open starts begin near the goal grasp, and their
//! largest distance — the frontier — moves out each time the policy succeeds from its edge.
//!
//! A fixed mixture of distances (`EnvParams::near_clearance` alone) spends most episodes where
//! the policy already succeeds or cannot yet: run N learned its grasp from 0–1 cm but from 2 cm
//! only a fifth of the time after 50 minutes (`BENCHMARKS.md`, "The approach — why a grasp
//! from above failed, an outward start, a reach in the finger actions (2026-12-14)"). The
//! frontier keeps half the open starts at the edge of what the policy can do.
//!
//! The state ([`Frontier`]) belongs to one vector of environments and lives in memory only:
//! an actor that restarts begins again at [`StartCurriculum::first`].

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::EnvError;

/// How the frontier of start distances moves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartCurriculum {
    /// The first frontier (m): open starts lie at most this far from the goal until the
    /// first promotion. Default 0.01.
    pub first: f32,
    /// How far the frontier moves out at a promotion (m). The outermost `step` below the
    /// frontier is its band. Default 0.005.
    pub step: f32,
    /// The share of open starts drawn in the band; the rest are drawn uniformly between
    /// `near_clearance` (0 when unset) and the frontier. Default 0.5.
    pub band_share: f32,
    /// The success rate of a window of episodes started in the band at which the frontier
    /// moves out. Default 0.5.
    pub promote_at: f32,
    /// How many band episodes each judgement reads. Windows do not overlap: a rolling one
    /// would be judged after every episode and promote on the first lucky streak. Default 32.
    pub window: usize,
}

impl Default for StartCurriculum {
    fn default() -> Self {
        Self { first: 0.01, step: 0.005, band_share: 0.5, promote_at: 0.5, window: 32 }
    }
}

impl StartCurriculum {
    /// Refuses values no curriculum can run with, naming the field; `near` and `far` are the
    /// task's `near_clearance` (0 when unset) and `hand_clearance`.
    pub fn validate(&self, near: f32, far: f32) -> Result<(), EnvError> {
        let bad = |field: &str, value: String, range: &str| {
            Err(EnvError::Params(format!("curriculum.{field} {value} is not {range}")))
        };
        if !(self.first >= near && self.first <= far) {
            return bad(
                "first",
                self.first.to_string(),
                &format!("a distance in [near_clearance {near}, hand_clearance {far}]"),
            );
        }
        if !(self.step > 0.0 && self.step.is_finite()) {
            return bad("step", self.step.to_string(), "a positive distance");
        }
        if !(0.0..=1.0).contains(&self.band_share) {
            return bad("band_share", self.band_share.to_string(), "a share in [0, 1]");
        }
        if !(self.promote_at > 0.0 && self.promote_at <= 1.0) {
            return bad("promote_at", self.promote_at.to_string(), "a success rate in (0, 1]");
        }
        if self.window == 0 {
            return bad("window", self.window.to_string(), "a positive number of episodes");
        }
        Ok(())
    }

    /// A start distance under the frontier `limit`, at least `near`: in the band with
    /// probability `band_share`, else anywhere in [near, limit].
    pub fn draw(&self, near: f32, limit: f32, rng: &mut impl Rng) -> f32 {
        let band_floor = (limit - self.step).max(near);
        let floor = if rng.random_bool(f64::from(self.band_share)) { band_floor } else { near };
        rng.random_range(floor..=limit)
    }
}

/// One vector's frontier and the count of its current window of band episodes.
#[derive(Clone, Debug)]
pub struct Frontier {
    params: StartCurriculum,
    far: f32,
    limit: f32,
    /// Band episodes in the current window, and how many of them succeeded.
    episodes: usize,
    successes: usize,
}

impl Frontier {
    /// The frontier at [`StartCurriculum::first`], never to pass `far` (the task's
    /// `hand_clearance`).
    pub fn new(params: StartCurriculum, far: f32) -> Self {
        let limit = params.first.min(far);
        Self { params, far, limit, episodes: 0, successes: 0 }
    }

    /// The largest start distance now (m).
    pub fn limit(&self) -> f32 {
        self.limit
    }

    /// Counts a finished episode that started `clearance` from the goal; `true` when that
    /// moved the frontier out. Only band episodes count, and the band lies beyond the previous
    /// frontier, so an episode drawn before a promotion never judges the next one.
    pub fn record(&mut self, clearance: f32, success: bool) -> bool {
        if clearance <= self.limit - self.params.step || self.limit >= self.far {
            return false;
        }
        self.episodes += 1;
        self.successes += usize::from(success);
        if self.episodes < self.params.window {
            return false;
        }
        let promote = self.successes as f32 >= self.params.promote_at * self.params.window as f32;
        (self.episodes, self.successes) = (0, 0);
        if promote {
            // Snapped to `far` within rounding, so the last step lands on it exactly.
            let next = self.limit + self.params.step;
            self.limit = if next >= self.far - 1e-3 * self.params.step { self.far } else { next };
        }
        promote
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn params() -> StartCurriculum {
        StartCurriculum { first: 0.01, step: 0.005, band_share: 0.5, promote_at: 0.5, window: 4 }
    }

    #[test]
    fn the_frontier_moves_out_once_its_band_succeeds_and_stops_at_the_clearance() {
        let mut f = Frontier::new(params(), 0.02);
        // Successes inside the band's floor teach nothing about the edge.
        for _ in 0..10 {
            assert!(!f.record(0.004, true));
        }
        assert_eq!(f.limit(), 0.01);
        // A window of four band episodes, one success: judged, held, and a fresh window.
        assert!(!f.record(0.009, true) && !f.record(0.008, false) && !f.record(0.01, false));
        assert!(!f.record(0.007, false));
        assert_eq!(f.limit(), 0.01);
        // Two successes early in a window wait for its end; half of four moves it out.
        assert!(!f.record(0.009, true) && !f.record(0.008, true) && !f.record(0.01, false));
        assert!(f.record(0.007, false));
        assert_eq!(f.limit(), 0.015);
        // An episode drawn under the old frontier is not in the new band.
        assert!(!f.record(0.01, true));
        for _ in 0..3 {
            assert!(!f.record(0.014, true));
        }
        assert!(f.record(0.012, true));
        assert_eq!(f.limit(), 0.02);
        for _ in 0..8 {
            assert!(!f.record(0.02, true), "no further than hand_clearance");
        }
        assert_eq!(f.limit(), 0.02);
    }

    #[test]
    fn failures_hold_the_frontier() {
        let mut f = Frontier::new(params(), 0.05);
        for i in 0..40 {
            f.record(0.009, i % 4 == 0);
        }
        assert_eq!(f.limit(), 0.01, "a quarter is below promote_at");
    }

    #[test]
    fn draws_lie_under_the_frontier_and_half_in_its_band() {
        let (c, mut rng) = (params(), ChaCha8Rng::seed_from_u64(3));
        let draws: Vec<f32> = (0..4000).map(|_| c.draw(0.0, 0.03, &mut rng)).collect();
        assert!(draws.iter().all(|d| (0.0..=0.03).contains(d)));
        let band = draws.iter().filter(|&&d| d > 0.025).count() as f32 / draws.len() as f32;
        // Half drawn in the band, plus the uniform half's sixth of it.
        assert!((band - (0.5 + 0.5 / 6.0)).abs() < 0.03, "{band}");
        // A near clearance inside the band bounds both draws.
        for _ in 0..100 {
            assert!((0.02..=0.021).contains(&c.draw(0.02, 0.021, &mut rng)));
        }
    }

    #[test]
    fn bad_values_are_refused_by_name() {
        let cases = [
            (StartCurriculum { first: 0.2, ..params() }, "curriculum.first"),
            (StartCurriculum { first: 0.001, ..params() }, "curriculum.first"),
            (StartCurriculum { step: 0.0, ..params() }, "curriculum.step"),
            (StartCurriculum { band_share: 1.5, ..params() }, "curriculum.band_share"),
            (StartCurriculum { promote_at: 0.0, ..params() }, "curriculum.promote_at"),
            (StartCurriculum { window: 0, ..params() }, "curriculum.window"),
        ];
        for (c, field) in cases {
            let e = c.validate(0.005, 0.1).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        params().validate(0.0, 0.1).unwrap();
    }
}
