//! The whole of §A for one object instance: settle it on the table, draw starting grasps,
//! anneal them, validate each in the simulator and measure its Q1, and gather the result as
//! one dataset file's content ([`ObjectGrasps`]).

use nalgebra::{Isometry3, Point3, convert};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unidex_common::metrics::{ContactFinder, Penetration, Q1Params, q1};
use unidex_common::objects::PreparedObject;

use crate::error::ProposerError;
use crate::synth::anneal::{AnnealParams, Annealer, Grasp};
use crate::synth::dataset::{GraspRecord, ObjectGrasps};
use crate::synth::energy::{Energy, EnergyTerms, EnergyWeights};
use crate::synth::hand::SynthHand;
use crate::synth::init::{InitParams, Initializer};
use crate::synth::object::SceneObject;
use crate::synth::settle::{SettleParams, settle};
use crate::synth::state::HandState;
use crate::synth::validate::{ValidateParams, Validation, Validator};

/// Every number of grasp synthesis, as one value to log and store with each dataset file.
/// The default is the `paper` preset; [`crate::synth::presets`] has the others.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthParams {
    /// Which preset these values started from ([`crate::synth::presets::PRESETS`]). Default `"paper"`.
    pub preset: String,
    /// Dropping and settling the object (see [`SettleParams`]).
    pub settle: SettleParams,
    /// The starting grasps (see [`InitParams`]).
    pub init: InitParams,
    /// The optimiser (see [`AnnealParams`]; `steps` is eq. 1's 6000 by default).
    pub anneal: AnnealParams,
    /// The energy's weights (see [`EnergyWeights`]).
    pub weights: EnergyWeights,
    /// Validation in the simulator (see [`ValidateParams`]).
    pub validate: ValidateParams,
    /// How Q1 is measured (see [`Q1Params`]).
    pub q1: Q1Params,
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            preset: "paper".into(),
            settle: SettleParams::default(),
            init: InitParams::default(),
            anneal: AnnealParams::default(),
            weights: EnergyWeights::default(),
            validate: ValidateParams::default(),
            q1: Q1Params::default(),
        }
    }
}

/// How far one object's synthesis has come, for progress displays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SynthProgress {
    /// Optimiser steps taken by every grasp so far, of `of`.
    Annealed {
        /// Steps done.
        steps: usize,
        /// Steps in all.
        of: usize,
    },
    /// Grasps validated so far, of `of`.
    Validated {
        /// Grasps done.
        grasps: usize,
        /// Grasps in all.
        of: usize,
    },
}

/// Synthesises grasps of one hand: the parameters resolved against it once.
pub struct Synthesizer {
    hand: SynthHand,
    params: SynthParams,
    init: Initializer,
    contacts: ContactFinder,
}

/// Progress reports per object while annealing: often enough for a smooth bar, rarely
/// enough that reporting costs nothing.
const ANNEAL_REPORTS: usize = 100;

impl Synthesizer {
    /// A synthesiser for `hand` with `params`; refuses parameters out of range by name.
    pub fn new(hand: SynthHand, params: SynthParams) -> Result<Self, ProposerError> {
        let init = Initializer::new(&hand, params.init.clone())?;
        params.validate.validate()?;
        let contacts = ContactFinder::new(hand.model())?;
        Ok(Self { hand, params, init, contacts })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &SynthParams {
        &self.params
    }

    /// The hand.
    #[must_use]
    pub fn hand(&self) -> &SynthHand {
        &self.hand
    }

    /// The parameters as the JSON text stored with every file.
    pub fn config_json(&self) -> Result<String, ProposerError> {
        serde_json::to_string(&self.params).map_err(|e| ProposerError::InvalidParams {
            what: "synth",
            problem: format!("cannot be written as JSON: {e}"),
        })
    }

    /// `count` grasps of `object` (of `category`, at `scale`), everything drawn from `seed`:
    /// settled, annealed, validated and measured. Grasps run in parallel on rayon's pool;
    /// `progress` hears how far they are. Errors name the object.
    pub fn object(
        &self,
        object: &PreparedObject,
        category: &str,
        scale: f32,
        count: usize,
        seed: u64,
        progress: &(dyn Fn(SynthProgress) + Sync),
    ) -> Result<ObjectGrasps, ProposerError> {
        let p = &self.params;
        // The drop has a stream of its own: grasp ids take the others from 0 up.
        let mut drop_rng = ChaCha8Rng::seed_from_u64(seed);
        drop_rng.set_stream(u64::MAX);
        let pose = settle(object, self.hand.model(), &p.settle, &mut drop_rng)?;
        let scene = SceneObject::from_prepared(object, pose)?;
        let energy = Energy::new(&self.hand, &scene, p.weights.clone());
        let annealer = Annealer::new(p.anneal.clone());
        let named = |e: ProposerError| e.with_object(&object.id);
        let mut grasps: Vec<Grasp> =
            annealer.start(&energy, &self.init, seed, 0..count as u64).map_err(named)?;
        let total = p.anneal.steps;
        let chunk = total.div_ceil(ANNEAL_REPORTS).max(1);
        let mut done = 0;
        while done < total {
            let steps = chunk.min(total - done);
            annealer.run(&energy, &mut grasps, steps).map_err(named)?;
            done += steps;
            progress(SynthProgress::Annealed { steps: done, of: total });
        }

        let validator = Validator::new(&self.hand, p.validate.clone())?;
        let validated = std::sync::atomic::AtomicUsize::new(0);
        let records = grasps
            .par_iter()
            .map(|g| {
                let verdict = validator.validate(&scene, &object.pieces, &g.hand)?;
                let record = self.record(object, &pose, g, &verdict)?;
                let n = validated.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(SynthProgress::Validated { grasps: n, of: count });
                Ok(record)
            })
            .collect::<Result<Vec<_>, ProposerError>>()
            .map_err(named)?;
        Ok(ObjectGrasps {
            object_id: object.id.clone(),
            category: category.to_owned(),
            scale,
            seed,
            joint_names: self.hand.model().joints.iter().map(|j| j.name.clone()).collect(),
            config: self.config_json()?,
            grasps: records,
        })
    }

    /// The stored form of grasp `g` with its verdict and Q1.
    fn record(
        &self,
        object: &PreparedObject,
        pose: &Isometry3<f64>,
        g: &Grasp,
        verdict: &Validation,
    ) -> Result<GraspRecord, ProposerError> {
        let h = &g.hand;
        let q = h.rotation.quaternion();
        let o = pose.rotation.quaternion();
        let t = &pose.translation.vector;
        let terms: &EnergyTerms = &g.terms;
        Ok(GraspRecord {
            translation: [h.translation.x as f32, h.translation.y as f32, h.translation.z as f32],
            rotation: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            joints: h.joints.iter().map(|&v| v as f32).collect(),
            object_pose: [t.x, t.y, t.z, o.w, o.i, o.j, o.k].map(|v| v as f32),
            valid: verdict.passed,
            held: verdict.held,
            touching: verdict.touching,
            q1: self.quality(object, pose, h, verdict)?,
            penetration: verdict.penetration,
            table_penetration: verdict.table_penetration,
            displacement: verdict.displacements,
            energy: terms.values().map(|v| v as f32),
        })
    }

    /// Q1 of `grasp` (§C.3.1), measured in the object's frame against its surface cloud, its
    /// penetration gates reading the `verdict`'s depths. NaN when the wrench hull cannot be
    /// built (one grasp's measurement, not the run, is lost).
    fn quality(
        &self,
        object: &PreparedObject,
        pose: &Isometry3<f64>,
        grasp: &HandState,
        verdict: &Validation,
    ) -> Result<f32, ProposerError> {
        let chain = self.hand.chain();
        let mut poses = vec![Isometry3::identity(); chain.link_count()];
        chain.forward(grasp, &mut poses)?;
        let to_object = pose.inverse();
        let local: Vec<Isometry3<f32>> = poses.iter().map(|p| convert(to_object * p)).collect();
        let params = &self.params.q1;
        let contacts = self.contacts.contacts(&local, &object.cloud, params)?;
        let depth = Penetration {
            object: f64::from(verdict.penetration),
            table: f64::from(verdict.table_penetration),
        };
        Ok(q1(&contacts, &Point3::origin(), &depth, params).map_or(f32::NAN, |v| v as f32))
    }
}

/// The seed of object `id`'s grasps under the run seed `seed`: FNV-1a of the id mixed with the
/// seed, so an object's grasps depend on the run seed and the object alone, not on which
/// other objects a run selects or their order.
#[must_use]
pub fn object_seed(seed: u64, id: &str) -> u64 {
    const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;
    let hash = id.bytes().fold(FNV_OFFSET, |h, b| (h ^ u64::from(b)).wrapping_mul(FNV_PRIME));
    // SplitMix64's finaliser spreads the seed's bits before they meet the hash.
    let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    hash ^ z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_seeds_depend_on_the_seed_and_the_id_only() {
        assert_eq!(object_seed(0, "box-000-s0.08"), object_seed(0, "box-000-s0.08"));
        assert_ne!(object_seed(0, "box-000-s0.08"), object_seed(1, "box-000-s0.08"));
        assert_ne!(object_seed(0, "box-000-s0.08"), object_seed(0, "box-001-s0.08"));
    }

    #[test]
    fn params_serialise_and_fill_defaults() {
        let p: SynthParams = serde_json::from_str(r#"{"anneal": {"steps": 200}}"#).unwrap();
        assert_eq!(p.anneal.steps, 200);
        assert_eq!(p.validate, ValidateParams::default());
        let back: SynthParams = serde_json::from_value(serde_json::to_value(&p).unwrap()).unwrap();
        assert_eq!(back, p);
    }
}
