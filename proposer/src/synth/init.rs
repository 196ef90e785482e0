//! The starting grasps of §A: the hand above the settled object, its palm facing it along a
//! jittered approach direction, the joints drawn around a natural open pose (DexGraspNet's
//! `initialize_convex_hull`, adapted to a table: the hand never starts below the object).

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_3, FRAC_PI_6, TAU};

use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::ProposerError;
use crate::synth::coupling::Coupling;
use crate::synth::hand::SynthHand;
use crate::synth::object::SceneObject;
use crate::synth::state::HandState;

/// How starting grasps are drawn.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitParams {
    /// Largest angle between the approach direction (object centre → hand) and straight up
    /// (rad), drawn uniformly over that cap of the sphere. Default π/3: from above and from
    /// the side, never from under the table.
    pub max_polar: f64,
    /// Nearest distance of the hand's grasp centre beyond the object's extent along the
    /// approach direction (m). Default 0.03.
    pub gap_min: f64,
    /// Farthest such distance (m), drawn uniformly between the two. Default 0.06.
    pub gap_max: f64,
    /// Largest angle between the palm's normal and the line to the object (rad), the jitter of
    /// the approach. Default π/6, DexGraspNet's.
    pub max_tilt: f64,
    /// Standard deviation of each joint around the open pose, as a fraction of the joint's
    /// range (truncated to the range). Default 0.1, DexGraspNet's `jitter_strength`.
    pub joint_jitter: f64,
    /// Outward normal of the palm in the root frame. Default (0, −1, 0): the ShadowHand's
    /// palm faces −y (SPEC "The hand").
    pub palm_normal: Vector3<f64>,
    /// The open pose the joints are drawn around, by joint name (rad or m). A joint not named
    /// starts from 0 clamped into its limits. Default: DexGraspNet's canonical ShadowHand
    /// pose (fingers spread slightly and half bent at the middle joint, the thumb opposed).
    pub open_pose: BTreeMap<String, f64>,
}

impl Default for InitParams {
    fn default() -> Self {
        let open = [
            ("FFJ3", 0.1),
            ("FFJ1", 0.6),
            ("MFJ1", 0.6),
            ("RFJ3", -0.1),
            ("RFJ1", 0.6),
            ("LFJ3", -0.2),
            ("LFJ1", 0.6),
            ("THJ3", 1.2),
            ("THJ1", -0.2),
        ];
        Self {
            max_polar: FRAC_PI_3,
            gap_min: 0.03,
            gap_max: 0.06,
            max_tilt: FRAC_PI_6,
            joint_jitter: 0.1,
            palm_normal: -Vector3::y(),
            open_pose: open.into_iter().map(|(n, v)| (n.to_owned(), v)).collect(),
        }
    }
}

impl InitParams {
    /// `Ok` when every field is in its range: angles in [0, π], 0 ≤ gap_min ≤ gap_max, a
    /// non-negative jitter and a finite non-zero palm normal.
    pub fn validate(&self) -> Result<(), ProposerError> {
        let bad = |what, problem: String| Err(ProposerError::InvalidParams { what, problem });
        let pi = std::f64::consts::PI;
        if !(0.0..=pi).contains(&self.max_polar) {
            return bad("init.max_polar", format!("{} is not an angle in [0, π]", self.max_polar));
        }
        if !(0.0..=pi).contains(&self.max_tilt) {
            return bad("init.max_tilt", format!("{} is not an angle in [0, π]", self.max_tilt));
        }
        if !(0.0 <= self.gap_min && self.gap_min <= self.gap_max && self.gap_max.is_finite()) {
            return bad(
                "init.gap_min, init.gap_max",
                format!("[{}, {}] is not a range of distances", self.gap_min, self.gap_max),
            );
        }
        if !(self.joint_jitter >= 0.0 && self.joint_jitter.is_finite()) {
            return bad("init.joint_jitter", format!("{} is not a non-negative fraction", self.joint_jitter));
        }
        if !(self.palm_normal.iter().all(|v| v.is_finite()) && self.palm_normal.norm() > 1e-9) {
            return bad("init.palm_normal", format!("{:?} is not a direction", self.palm_normal));
        }
        Ok(())
    }
}

/// Draws starting states for one hand.
#[derive(Clone, Debug)]
pub struct Initializer {
    params: InitParams,
    palm_normal: Unit<Vector3<f64>>,
    open: Vec<f64>,
    limits: Vec<(f64, f64)>,
    coupling: Coupling,
    /// Mean of the contact pool in the root frame at the open pose: the point that is aimed at
    /// the object.
    grasp_center: Point3<f64>,
}

/// Attempts at a truncated-normal joint value before falling back to the mean.
const TRUNCATION_TRIES: usize = 32;

impl Initializer {
    /// Resolves `params` against `hand`: the open pose's joint names must exist, the ranges
    /// must be ranges and the palm normal a direction.
    pub fn new(hand: &SynthHand, params: InitParams) -> Result<Self, ProposerError> {
        params.validate()?;
        let model = hand.model();
        let limits: Vec<(f64, f64)> = model.joints.iter().map(|j| (j.lower, j.upper)).collect();
        let mut open: Vec<f64> = model.joints.iter().map(|j| j.clamp(0.0)).collect();
        for (name, &value) in &params.open_pose {
            let j = model.joint_index(name)?;
            open[j] = model.joints[j].clamp(value);
        }
        // The open pose as the simulated hand would take it: J0 from J1.
        hand.coupling().apply(&mut open)?;
        let palm_normal = Unit::new_normalize(params.palm_normal);
        let open_state = HandState {
            translation: Vector3::zeros(),
            rotation: UnitQuaternion::identity(),
            joints: open.clone(),
        };
        let mut poses = vec![Isometry3::identity(); hand.chain().link_count()];
        hand.chain().forward(&open_state, &mut poses)?;
        let pool = hand.contact_pool();
        let sum: Vector3<f64> = pool.iter().map(|p| (poses[p.link] * p.pos).coords).sum();
        let grasp_center = Point3::from(sum / pool.len() as f64);
        Ok(Self { params, palm_normal, open, limits, coupling: hand.coupling().clone(), grasp_center })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &InitParams {
        &self.params
    }

    /// A starting state above `object`, its coupled joints following their leaders.
    pub fn sample(&self, object: &SceneObject, rng: &mut impl Rng) -> HandState {
        let p = &self.params;
        // Uniform on the cap: cos θ uniform in [cos max_polar, 1].
        let cos_polar = rng.random_range(p.max_polar.cos().min(1.0)..=1.0);
        let approach = spherical(Vector3::z_axis(), cos_polar, rng.random_range(0.0..TAU));
        // The palm faces the object, tilted away from the centre line by up to max_tilt.
        let facing = spherical(
            Unit::new_unchecked(-approach.into_inner()),
            rng.random_range(0.0..=p.max_tilt).cos(),
            rng.random_range(0.0..TAU),
        );
        let align = UnitQuaternion::rotation_between_axis(&self.palm_normal, &facing).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&perpendicular(&facing), std::f64::consts::PI)
        });
        let rotation = UnitQuaternion::from_axis_angle(&facing, rng.random_range(0.0..TAU)) * align;

        let center = object.center();
        let extent = object
            .surface_points()
            .iter()
            .map(|x| (x.cast::<f64>() - center).dot(&approach))
            .fold(0.0, f64::max);
        let gap = rng.random_range(p.gap_min..=p.gap_max);
        let aim = center + approach.into_inner() * (extent + gap);
        let translation = aim.coords - rotation * self.grasp_center.coords;

        let mut joints: Vec<f64> = self
            .open
            .iter()
            .zip(&self.limits)
            .map(|(&mean, &(lower, upper))| {
                let range = if (upper - lower).is_finite() { upper - lower } else { TAU };
                let sd = p.joint_jitter * range;
                (0..TRUNCATION_TRIES)
                    .map(|_| mean + sd * standard_normal(rng))
                    .find(|q| (lower..=upper).contains(q))
                    .unwrap_or(mean)
            })
            .collect();
        // A follower's own draw is overwritten: only the leaders are free.
        self.coupling.apply(&mut joints).expect("the open pose is sized from the same hand");
        HandState { translation, rotation, joints }
    }
}

/// The unit vector at polar angle acos(`cos_polar`) from `pole` and azimuth `azimuth` about it.
fn spherical(pole: Unit<Vector3<f64>>, cos_polar: f64, azimuth: f64) -> Unit<Vector3<f64>> {
    let a = perpendicular(&pole);
    let b = pole.cross(&a);
    let sin_polar = (1.0 - cos_polar * cos_polar).max(0.0).sqrt();
    Unit::new_normalize(
        pole.into_inner() * cos_polar + (a.into_inner() * azimuth.cos() + b * azimuth.sin()) * sin_polar,
    )
}

/// Some unit vector perpendicular to `v`.
fn perpendicular(v: &Unit<Vector3<f64>>) -> Unit<Vector3<f64>> {
    let other = if v.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    Unit::new_normalize(v.cross(&other))
}

/// A standard normal draw (Box–Muller).
fn standard_normal(rng: &mut impl Rng) -> f64 {
    // 1 − u lies in (0, 1], so the logarithm is finite.
    let u: f64 = 1.0 - rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (TAU * rng.random::<f64>()).cos()
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::synth::test_support::bundled_box;

    #[test]
    fn defaults_are_documented() {
        let p = InitParams::default();
        assert_eq!((p.max_polar, p.max_tilt, p.joint_jitter), (FRAC_PI_3, FRAC_PI_6, 0.1));
        assert_eq!((p.gap_min, p.gap_max, p.palm_normal), (0.03, 0.06, -Vector3::y()));
        assert_eq!((p.open_pose["THJ3"], p.open_pose["FFJ1"], p.open_pose.len()), (1.2, 0.6, 9));
    }

    /// Starts lie above the object, at the drawn gap along a direction within the cap, with the
    /// palm turned toward the object within the tilt, and the joints within their limits and
    /// coupled.
    #[test]
    fn starts_face_the_object_from_above() {
        let hand = SynthHand::shadow_hand().unwrap();
        let object = bundled_box();
        let init = Initializer::new(&hand, InitParams::default()).unwrap();
        let p = init.params();
        let rng = &mut ChaCha8Rng::seed_from_u64(9);
        let c = object.center();
        for _ in 0..200 {
            let s = init.sample(&object, rng);
            let aim = s.root() * init.grasp_center;
            let approach = (aim - c).normalize();
            assert!(approach.z >= p.max_polar.cos() - 1e-9, "{approach:?}");
            let extent = object
                .surface_points()
                .iter()
                .map(|x| (x.cast::<f64>() - c).dot(&approach))
                .fold(0.0, f64::max);
            let gap = (aim - c).norm() - extent;
            assert!((p.gap_min - 1e-6..=p.gap_max + 1e-6).contains(&gap), "gap {gap}");
            let palm = s.rotation * p.palm_normal;
            assert!(palm.angle(&-approach) <= p.max_tilt + 1e-9);
            for (q, j) in s.joints.iter().zip(&hand.model().joints) {
                assert!((j.lower..=j.upper).contains(q), "{}: {q}", j.name);
            }
            assert_eq!(hand.coupling().violation(&s.joints).unwrap(), 0.0);
        }
    }

    #[test]
    fn bad_params_are_refused_by_name() {
        let hand = SynthHand::shadow_hand().unwrap();
        let bad = [
            InitParams { gap_min: 0.1, gap_max: 0.05, ..Default::default() },
            InitParams { max_tilt: -0.1, ..Default::default() },
            InitParams { palm_normal: Vector3::zeros(), ..Default::default() },
        ];
        for (params, name) in bad.into_iter().zip(["gap_min", "max_tilt", "palm_normal"]) {
            let err = Initializer::new(&hand, params).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
    }

    #[test]
    fn an_unknown_joint_in_the_open_pose_is_named() {
        let hand = SynthHand::shadow_hand().unwrap();
        let mut params = InitParams::default();
        params.open_pose.insert("WRJ1".into(), 0.0);
        let err = Initializer::new(&hand, params).unwrap_err().to_string();
        assert!(err.contains("WRJ1") && err.contains("FFJ3"), "{err}");
    }
}
