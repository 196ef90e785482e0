//! The annealed optimiser of §A (DexGraspNet's `Annealing`): RMSProp-scaled gradient steps on
//! the hand state, contacts redrawn at random, each proposal accepted by the Metropolis rule at
//! a falling temperature.
//!
//! Every grasp carries its own ChaCha stream (seed, grasp id) and its own RMSProp statistics,
//! so a grasp's trajectory is a function of the seed and its id alone: bit-identical whatever
//! the batch, its order or the number of threads. DexGraspNet averages the squared gradients
//! over the batch instead, which ties each grasp to the others in its batch.
//!
//! Coupled joints (the ShadowHand's J0) are no variables of their own: every state is coupled
//! ([`Coupling::apply`]) before it is evaluated, and the follower's gradient is folded into its
//! leader ([`Coupling::fold_gradient`]), so every grasp is one the simulated hand can take.
//!
//! [`Coupling::apply`]: crate::synth::coupling::Coupling::apply
//! [`Coupling::fold_gradient`]: crate::synth::coupling::Coupling::fold_gradient

use std::ops::Range;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::ProposerError;
use crate::synth::energy::{Energy, EnergyTerms, Workspace};
use crate::synth::init::Initializer;
use crate::synth::state::{HandState, Tangent};

/// The optimiser's parameters. Defaults are DexGraspNet's, which UniDexGrasp §A follows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnnealParams {
    /// Steps per grasp. Default 6000 (§A).
    pub steps: usize,
    /// Contacts per grasp, drawn from the hand's contact pool. Default 4.
    pub contacts: usize,
    /// Probability, per step and contact, that the contact is redrawn. Default 0.5.
    pub switch_probability: f64,
    /// Step size at step 0, per RMSProp-normalised component (m or rad). Default 0.005.
    pub step_size: f64,
    /// Factor on the step size every `step_size_period` steps. Default 0.95.
    pub step_size_decay: f64,
    /// Steps between step-size decays. Default 50.
    pub step_size_period: usize,
    /// RMSProp μ: weight of the newest squared gradient in the running mean, as DexGraspNet's
    /// `optimizer.py` writes it (`v ← μ·g² + (1 − μ)·v`). Default 0.98.
    pub rmsprop_mu: f64,
    /// Added to the RMS in the step's denominator. Default 1e-6.
    pub rmsprop_epsilon: f64,
    /// Metropolis temperature at step 0 (energy units). Default 18.
    pub temperature: f64,
    /// Factor on the temperature every `temperature_period` steps. Default 0.95.
    pub temperature_decay: f64,
    /// Steps between temperature decays. Default 30.
    pub temperature_period: usize,
}

impl Default for AnnealParams {
    fn default() -> Self {
        Self {
            steps: 6000,
            contacts: 4,
            switch_probability: 0.5,
            step_size: 0.005,
            step_size_decay: 0.95,
            step_size_period: 50,
            rmsprop_mu: 0.98,
            rmsprop_epsilon: 1e-6,
            temperature: 18.0,
            temperature_decay: 0.95,
            temperature_period: 30,
        }
    }
}

impl AnnealParams {
    /// Step size at step `t`: `step_size · decay^⌊t / period⌋`.
    #[must_use]
    pub fn step_size_at(&self, t: usize) -> f64 {
        self.step_size * decay(self.step_size_decay, t, self.step_size_period)
    }

    /// Metropolis temperature at step `t`: `temperature · decay^⌊t / period⌋`.
    #[must_use]
    pub fn temperature_at(&self, t: usize) -> f64 {
        self.temperature * decay(self.temperature_decay, t, self.temperature_period)
    }
}

fn decay(factor: f64, t: usize, period: usize) -> f64 {
    factor.powi(i32::try_from(t / period.max(1)).unwrap_or(i32::MAX))
}

/// One grasp being optimised: its current state, contacts and energy, and the optimiser's
/// memory of it.
#[derive(Clone, Debug)]
pub struct Grasp {
    /// The grasp's id: its random stream under the batch seed.
    pub id: u64,
    /// The current (last accepted) hand state.
    pub hand: HandState,
    /// The current contacts (indices into the hand's contact pool).
    pub contacts: Vec<usize>,
    /// The current energy's terms.
    pub terms: EnergyTerms,
    /// The current total energy (eq. 1).
    pub energy: f64,
    /// Steps taken so far: the schedules' clock.
    pub steps: usize,
    /// Proposals accepted so far.
    pub accepted: usize,
    /// Proposals rejected because their energy or gradient was NaN or infinite.
    pub non_finite: usize,
    gradient: Tangent,
    mean_square: Tangent,
    rng: ChaCha8Rng,
}

/// The annealed optimiser: owns only its parameters; grasps are passed in as `&mut`.
#[derive(Clone, Debug, Default)]
pub struct Annealer {
    /// The parameters.
    pub params: AnnealParams,
}

impl Annealer {
    /// An optimiser with `params`.
    #[must_use]
    pub fn new(params: AnnealParams) -> Self {
        Self { params }
    }

    /// Starting grasps `ids` on `energy`'s object, drawn by `init` from stream `(seed, id)`.
    pub fn start(
        &self,
        energy: &Energy<'_>,
        init: &Initializer,
        seed: u64,
        ids: Range<u64>,
    ) -> Result<Vec<Grasp>, ProposerError> {
        let pool = energy.hand().contact_pool().len();
        ids.into_par_iter()
            .map_init(
                || Workspace::new(energy.hand()),
                |ws, id| {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    rng.set_stream(id);
                    let hand = init.sample(energy.object(), &mut rng);
                    let contacts = (0..self.params.contacts).map(|_| rng.random_range(0..pool)).collect();
                    self.grasp(energy, ws, id, hand, contacts, rng)
                },
            )
            .collect()
    }

    /// A grasp starting from a given state (its coupled joints set from their leaders) and
    /// contacts, drawing its randomness from `rng`.
    pub fn grasp(
        &self,
        energy: &Energy<'_>,
        ws: &mut Workspace,
        id: u64,
        mut hand: HandState,
        contacts: Vec<usize>,
        rng: ChaCha8Rng,
    ) -> Result<Grasp, ProposerError> {
        let dof = energy.hand().chain().dof();
        energy.hand().coupling().apply(&mut hand.joints)?;
        let mut gradient = Tangent::zeros(dof);
        let terms = evaluate_coupled(energy, &hand, &contacts, ws, &mut gradient)?;
        let total = terms.total(energy.weights());
        if !total.is_finite() || !gradient.is_finite() {
            return Err(ProposerError::NonFiniteStart { grasp: id, energy: total });
        }
        Ok(Grasp {
            id,
            hand,
            contacts,
            terms,
            energy: total,
            steps: 0,
            accepted: 0,
            non_finite: 0,
            gradient,
            mean_square: Tangent::zeros(dof),
            rng,
        })
    }

    /// Advances every grasp by `steps` steps, spread over rayon's pool.
    pub fn run(&self, energy: &Energy<'_>, grasps: &mut [Grasp], steps: usize) -> Result<(), ProposerError> {
        grasps.par_iter_mut().try_for_each_init(
            || Workspace::new(energy.hand()),
            |ws, g| (0..steps).try_for_each(|_| self.step(energy, ws, g)),
        )
    }

    /// Advances every grasp to `params.steps` steps.
    pub fn finish(&self, energy: &Energy<'_>, grasps: &mut [Grasp]) -> Result<(), ProposerError> {
        grasps.par_iter_mut().try_for_each_init(
            || Workspace::new(energy.hand()),
            |ws, g| {
                while g.steps < self.params.steps {
                    self.step(energy, ws, g)?;
                }
                Ok(())
            },
        )
    }

    /// One proposal and its acceptance test for one grasp.
    pub fn step(&self, energy: &Energy<'_>, ws: &mut Workspace, g: &mut Grasp) -> Result<(), ProposerError> {
        let p = &self.params;
        let t = g.steps;
        let size = p.step_size_at(t);
        let mut delta = Tangent::zeros(g.gradient.joints.len());
        for ((d, v), grad) in delta.iter_mut().zip(g.mean_square.iter_mut()).zip(g.gradient.iter()) {
            *v = p.rmsprop_mu * grad * grad + (1.0 - p.rmsprop_mu) * *v;
            *d = -size * grad / (v.sqrt() + p.rmsprop_epsilon);
        }
        let mut hand = g.hand.clone();
        hand.retract(&delta);
        energy.hand().coupling().apply(&mut hand.joints)?;
        let pool = energy.hand().contact_pool().len();
        let contacts: Vec<usize> = g
            .contacts
            .iter()
            .map(|&c| {
                // Both draws every time, so the stream's position does not depend on outcomes.
                let switch = g.rng.random::<f64>() < p.switch_probability;
                let redrawn = g.rng.random_range(0..pool);
                if switch { redrawn } else { c }
            })
            .collect();
        let mut gradient = Tangent::zeros(g.gradient.joints.len());
        let terms = evaluate_coupled(energy, &hand, &contacts, ws, &mut gradient)?;
        let total = terms.total(energy.weights());
        let u: f64 = g.rng.random();
        g.steps += 1;
        if !total.is_finite() || !gradient.is_finite() {
            g.non_finite += 1;
            return Ok(());
        }
        if u < ((g.energy - total) / p.temperature_at(t)).exp() {
            g.accepted += 1;
            (g.hand, g.contacts, g.terms, g.energy, g.gradient) = (hand, contacts, terms, total, gradient);
        }
        Ok(())
    }
}

/// The terms at the coupled `hand` and, in `gradient`, the gradient of the energy as a function
/// of the free variables (root and leaders; the followers' components are zero).
fn evaluate_coupled(
    energy: &Energy<'_>,
    hand: &HandState,
    contacts: &[usize],
    ws: &mut Workspace,
    gradient: &mut Tangent,
) -> Result<EnergyTerms, ProposerError> {
    let terms = energy.evaluate(hand, contacts, ws, Some(gradient))?;
    energy.hand().coupling().fold_gradient(&hand.joints, &mut gradient.joints)?;
    Ok(terms)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::energy::EnergyWeights;
    use crate::synth::hand::SynthHand;
    use crate::synth::init::InitParams;
    use crate::synth::test_support::{bundled_box, cuboid_object, tangent_basis};

    #[test]
    fn defaults_are_documented() {
        let p = AnnealParams::default();
        assert_eq!((p.steps, p.contacts, p.switch_probability), (6000, 4, 0.5));
        assert_eq!((p.step_size, p.step_size_decay, p.step_size_period), (0.005, 0.95, 50));
        assert_eq!((p.rmsprop_mu, p.rmsprop_epsilon), (0.98, 1e-6));
        assert_eq!((p.temperature, p.temperature_decay, p.temperature_period), (18.0, 0.95, 30));
    }

    #[test]
    fn schedules_decay_in_stages() {
        let p = AnnealParams::default();
        assert_eq!(p.step_size_at(49), 0.005);
        assert!((p.step_size_at(50) - 0.005 * 0.95).abs() < 1e-15);
        assert!((p.step_size_at(5999) - 0.005 * 0.95f64.powi(119)).abs() < 1e-18);
        assert_eq!(p.temperature_at(29), 18.0);
        assert!((p.temperature_at(60) - 18.0 * 0.95 * 0.95).abs() < 1e-12);
    }

    /// A few hundred steps on a bundled box more than halve the mean energy, and a grasp's
    /// trajectory depends only on the seed and its id: not on the run, the batch around it or
    /// the number of threads.
    #[test]
    fn a_batch_on_a_box_lowers_its_energy_and_is_reproducible() {
        let hand = SynthHand::shadow_hand().unwrap();
        let object = bundled_box();
        let energy = Energy::new(&hand, &object, EnergyWeights::default());
        let init = Initializer::new(&hand, InitParams::default()).unwrap();
        let annealer = Annealer::new(AnnealParams { steps: 300, ..Default::default() });
        let run = |ids: Range<u64>, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut grasps = annealer.start(&energy, &init, 42, ids).unwrap();
                let start: Vec<f64> = grasps.iter().map(|g| g.energy).collect();
                annealer.finish(&energy, &mut grasps).unwrap();
                (start, grasps)
            })
        };
        let (start, grasps) = run(0..16, 2);
        let mean = |e: &mut dyn Iterator<Item = f64>| e.sum::<f64>() / 16.0;
        let (before, after) = (mean(&mut start.iter().copied()), mean(&mut grasps.iter().map(|g| g.energy)));
        assert!(after < 0.6 * before, "mean energy {before} -> {after}");
        assert!(grasps.iter().all(|g| g.steps == 300 && g.accepted > 0 && g.non_finite == 0));
        // Every grasp is one the simulated hand can take: J0 = coupled(J1) exactly.
        for g in &grasps {
            assert_eq!(hand.coupling().violation(&g.hand.joints).unwrap(), 0.0, "grasp {}", g.id);
        }

        let (_, again) = run(0..16, 2);
        let (_, alone) = run(5..6, 1);
        for (a, b) in grasps.iter().zip(&again).chain([(&grasps[5], &alone[0])]) {
            assert_eq!((a.id, &a.hand, &a.contacts), (b.id, &b.hand, &b.contacts));
            assert_eq!(a.energy.to_bits(), b.energy.to_bits());
        }
    }

    /// The folded gradient is the gradient of E(couple(q)): central differences that move one
    /// free variable and re-couple agree with it, on contacts at the distal links (whose
    /// J0 carries most of the gradient); a follower's component is zero and moving it alone
    /// changes nothing.
    #[test]
    fn the_coupled_gradient_matches_differences_through_the_coupling() {
        use nalgebra::{Isometry3, Translation3, UnitQuaternion};

        let hand = SynthHand::shadow_hand().unwrap();
        let object = cuboid_object(
            [0.03, 0.04, 0.05],
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.05), UnitQuaternion::identity()),
        );
        let weights =
            EnergyWeights { fc: 0.0, dis: 1.0, pen: 0.0, tpen: 0.0, joints: 1.0, spen: 0.0, hpen: 0.0 };
        let energy = Energy::new(&hand, &object, weights);
        let init = Initializer::new(&hand, InitParams::default()).unwrap();
        let model = hand.model();
        let distal: Vec<usize> = ["ffdistal", "mfdistal", "rfdistal", "lfdistal"]
            .iter()
            .map(|name| {
                let link = model.link_index(name).unwrap();
                hand.contact_pool().iter().position(|p| p.link == link).unwrap()
            })
            .collect();
        let dof = hand.chain().dof();
        let ws = &mut Workspace::new(&hand);
        let rng = &mut ChaCha8Rng::seed_from_u64(4);
        for _ in 0..3 {
            let state = init.sample(&object, rng);
            let mut grad = Tangent::zeros(dof);
            evaluate_coupled(&energy, &state, &distal, ws, &mut grad).unwrap();
            let value = |k: usize, d: f64, ws: &mut Workspace| {
                let mut s = state.clone();
                s.retract(&tangent_basis(dof, k, d));
                hand.coupling().apply(&mut s.joints).unwrap();
                energy.evaluate(&s, &distal, ws, None).unwrap().total(energy.weights())
            };
            let scale = grad.iter().map(f64::abs).fold(0.0, f64::max);
            let eps = 1e-5;
            for (k, analytic) in grad.iter().enumerate() {
                let numeric = (value(k, eps, ws) - value(k, -eps, ws)) / (2.0 * eps);
                assert!(
                    (numeric - analytic).abs() <= 1e-3 * scale,
                    "component {k}: numeric {numeric} vs analytic {analytic} (largest {scale})"
                );
            }
            for &(follower, leader) in hand.coupling().followers() {
                assert_eq!(grad.joints[follower], 0.0);
                assert!(grad.joints[leader] != 0.0, "{}", model.joints[leader].name);
            }
        }
    }
}
