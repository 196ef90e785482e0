//! Grasp validation in the simulator (§A): a grasp is valid when it holds the object against
//! gravity from each of the six axis directions, the object goes at most 1 mm into the hand,
//! and the hand stays above the table it was synthesised on (at most 1 cm below z = 0: the
//! validation worlds have no table, and a grasp through it is none a hand can take).
//!
//! Each direction gets a fresh rapier world with no table: the hand's root welded at the
//! grasp pose, the object at its grasp pose. A grasp optimised to touch exerts no force, so
//! the finger targets are set past the contacts and the position motors press (DexGraspNet's
//! practice): first with gravity off for [`ValidateParams::close_duration`] — the press
//! settles the contacts and moves the object a few millimetres, at most
//! [`ValidateParams::max_displacement`] —, then with gravity along the direction, when the
//! object must stay within `max_displacement` of where the close left it for
//! [`ValidateParams::duration`].
//!
//! The press: every link with a contact candidate within [`ValidateParams::contact_distance`]
//! of the surface pushes [`ValidateParams::press_force`] along the object's inward normal at
//! its nearest candidate. The finger targets are offset by the joint change whose motor
//! torques (stiffness × offset) produce those forces: Δq = −(F/k) Σᵢ Jᵢᵀnᵢ, each joint's
//! change at most [`ValidateParams::max_press`]. A press per link rather than per joint makes
//! a fingertip touching at a short lever press as hard as a whole finger touching at a long
//! one (`BENCHMARKS.md`, "Grasp synthesis", compares the two).

use nalgebra::{Isometry3, Point3, Vector3, convert};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unidex_common::hand::HandSdf;
use unidex_common::metrics::{object_penetration, table_penetration};
use unidex_common::objects::Mesh;
use unidex_common::sim::{SimError, SimParams, SimState, Tabletop};

use crate::error::ProposerError;
use crate::synth::chain::LinkForces;
use crate::synth::hand::SynthHand;
use crate::synth::object::SceneObject;
use crate::synth::state::{HandState, Tangent};

/// The six gravity directions a grasp must hold against, in the order of
/// [`Validation::displacements`]: +x, −x, +y, −y, +z, −z.
pub const GRAVITY_DIRECTIONS: [[f32; 3]; 6] =
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];

/// How grasps are validated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValidateParams {
    /// The validation worlds' physics; `gravity_direction` is overridden by each of
    /// [`GRAVITY_DIRECTIONS`]. Default: the environment's `SimParams::default()` with
    /// `table: false`, so the hand alone holds the object.
    pub sim: SimParams,
    /// The force with which each touching link presses into the object (N): the finger
    /// targets are offset by the joint change whose motor torques produce it. Default 4.
    pub press_force: f64,
    /// The largest change of one joint's target that a press makes (rad). Default 0.3.
    pub max_press: f64,
    /// A link touches when one of its contact candidates is closer to the object than this
    /// (m; inside counts). Default 0.005.
    pub contact_distance: f64,
    /// Simulated time the hand closes to the squeezed targets with gravity off, before gravity
    /// turns on (s). The press moves the object a little (a few mm) as the contacts settle;
    /// the hold is measured from where the object is then. Default 0.25.
    pub close_duration: f32,
    /// Simulated time per gravity direction, after the close (s). Default 1.0.
    pub duration: f32,
    /// Largest distance the object's frame may move from its start while a direction is
    /// simulated (m). Default 0.02.
    pub max_displacement: f32,
    /// Largest depth of the object's surface points inside the hand (m). Default 0.001.
    pub max_penetration: f32,
    /// Largest depth of the hand's collision geometry below the table top z = 0 (m). Default
    /// 0.01, the depth at which Q1's default parameters set it to 0 (§C.3.1).
    pub max_table_penetration: f32,
}

impl Default for ValidateParams {
    fn default() -> Self {
        Self {
            sim: SimParams { table: false, ..SimParams::default() },
            press_force: 4.0,
            max_press: 0.3,
            contact_distance: 0.005,
            close_duration: 0.25,
            duration: 1.0,
            max_displacement: 0.02,
            max_penetration: 0.001,
            max_table_penetration: 0.01,
        }
    }
}

impl ValidateParams {
    /// Control steps simulated per direction under gravity: `duration` at the simulator's
    /// control rate.
    #[must_use]
    pub fn steps(&self) -> usize {
        self.control_steps(self.duration)
    }

    /// Control steps the hand closes without gravity: `close_duration` at the control rate.
    #[must_use]
    pub fn close_steps(&self) -> usize {
        self.control_steps(self.close_duration)
    }

    fn control_steps(&self, seconds: f32) -> usize {
        (seconds * self.sim.control_hz).round().max(0.0) as usize
    }

    /// `Ok` when the numbers make sense: a finite non-negative squeeze, contact distance and
    /// duration, positive thresholds, and simulator parameters a world can be built from.
    pub fn validate(&self) -> Result<(), ProposerError> {
        let bad = |what, value: f64| {
            Err(ProposerError::InvalidParams {
                what, problem: format!("{value} is not a finite number ≥ 0")
            })
        };
        for (what, value) in [
            ("validate.press_force", self.press_force),
            ("validate.max_press", self.max_press),
            ("validate.contact_distance", self.contact_distance),
            ("validate.close_duration", f64::from(self.close_duration)),
            ("validate.duration", f64::from(self.duration)),
            ("validate.max_displacement", f64::from(self.max_displacement)),
            ("validate.max_penetration", f64::from(self.max_penetration)),
            ("validate.max_table_penetration", f64::from(self.max_table_penetration)),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return bad(what, value);
            }
        }
        self.sim.validate()?;
        Ok(())
    }
}

/// The verdict on one grasp.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// Held in every direction, and both penetrations within their limits.
    pub passed: bool,
    /// Whether the object stayed in the hand, per direction of [`GRAVITY_DIRECTIONS`].
    pub held: [bool; 6],
    /// The object's largest displacement from its start per direction (m); the simulation of
    /// a direction stops once it is past the limit, and a world gone non-finite reads
    /// infinity.
    pub displacements: [f32; 6],
    /// Deepest object surface point inside the hand (m, ≥ 0), by the hand SDF.
    pub penetration: f32,
    /// How far the hand reaches below the table top z = 0 (m, ≥ 0).
    pub table_penetration: f32,
}

/// Validates grasps of one hand.
pub struct Validator<'a> {
    hand: &'a SynthHand,
    sdf: HandSdf,
    params: ValidateParams,
}

impl<'a> Validator<'a> {
    /// A validator for `hand`'s grasps; refuses parameters out of range by name.
    pub fn new(hand: &'a SynthHand, params: ValidateParams) -> Result<Self, ProposerError> {
        params.validate()?;
        Ok(Self { hand, sdf: HandSdf::new(hand.model())?, params })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &ValidateParams {
        &self.params
    }

    /// Validates `grasp` of `object`, whose convex `pieces` (object frame) the simulator
    /// collides; the six directions run in parallel.
    pub fn validate(
        &self,
        object: &SceneObject,
        pieces: &[Mesh],
        grasp: &HandState,
    ) -> Result<Validation, ProposerError> {
        let poses = self.link_poses(grasp)?;
        let penetration = object_penetration(&self.sdf, &poses, object.surface_points())?;
        let table_penetration = table_penetration(self.hand.model(), &poses, 0.0)?;
        let targets = self.squeeze_targets(object, grasp)?;
        let displacements: Vec<f32> = GRAVITY_DIRECTIONS
            .par_iter()
            .map(|&direction| self.hold(object, pieces, grasp, &targets, direction))
            .collect::<Result<_, _>>()?;
        let mut out = Validation {
            passed: false,
            held: [false; 6],
            displacements: [0.0; 6],
            penetration,
            table_penetration,
        };
        for (k, d) in displacements.into_iter().enumerate() {
            out.displacements[k] = d;
            out.held[k] = d <= self.params.max_displacement;
        }
        out.passed = out.held.iter().all(|&h| h)
            && penetration <= self.params.max_penetration
            && table_penetration <= self.params.max_table_penetration;
        Ok(out)
    }

    /// The deepest point of `object`'s surface cloud inside the hand at `grasp` (m).
    pub fn penetration(&self, object: &SceneObject, grasp: &HandState) -> Result<f32, ProposerError> {
        Ok(object_penetration(&self.sdf, &self.link_poses(grasp)?, object.surface_points())?)
    }

    fn link_poses(&self, grasp: &HandState) -> Result<Vec<Isometry3<f32>>, ProposerError> {
        let chain = self.hand.chain();
        let mut poses = vec![Isometry3::identity(); chain.link_count()];
        chain.forward(grasp, &mut poses)?;
        Ok(poses.iter().map(|p| convert(*p)).collect())
    }

    /// The joint targets that press `grasp` into `object` (see the module docs): clamped to
    /// the limits and coupled; the grasp's own joints when no finger touches.
    pub fn squeeze_targets(
        &self,
        object: &SceneObject,
        grasp: &HandState,
    ) -> Result<Vec<f64>, ProposerError> {
        let chain = self.hand.chain();
        let mut poses = vec![Isometry3::identity(); chain.link_count()];
        chain.forward(grasp, &mut poses)?;
        // Each touching link's nearest candidate: (signed distance, point, outward normal).
        type Candidate = (f64, Point3<f64>, Vector3<f64>);
        let mut nearest: Vec<Option<Candidate>> = vec![None; chain.link_count()];
        for p in self.hand.contact_pool() {
            let x = poses[p.link] * p.pos;
            let surface = object.signed_distance(&x);
            let closer = nearest[p.link].is_none_or(|(d, _, _)| surface.distance < d);
            if surface.distance < self.params.contact_distance && closer {
                nearest[p.link] = Some((surface.distance, x, surface.normal));
            }
        }
        // Position motors of stiffness k turn a target offset Δq into torques k·Δq; the offset
        // whose torques make each touching link i push F into the object is
        // Δq = −(F/k) Σᵢ ∂dᵢ/∂q (statics: τ = Jᵀf, with ∂dᵢ/∂q = Jᵢᵀnᵢ). Links only the root
        // moves add nothing: they can push back, not press.
        let coupling = self.hand.coupling();
        let mut torque = Tangent::zeros(chain.dof());
        let mut forces = LinkForces::new(chain.link_count());
        for (link, contact) in nearest.iter().enumerate() {
            if let Some((_, point, normal)) = contact {
                forces.add(link, point, normal);
            }
        }
        chain.pull_back(grasp, &poses, &mut forces, &mut torque);
        coupling.fold_gradient(&grasp.joints, &mut torque.joints)?;
        let scale = self.params.press_force / f64::from(self.params.sim.finger_stiffness);
        let limit = self.params.max_press;
        let mut targets = grasp.joints.clone();
        for ((t, g), joint) in targets.iter_mut().zip(&torque.joints).zip(&self.hand.model().joints) {
            *t = joint.clamp(*t - (scale * g).clamp(-limit, limit));
        }
        coupling.apply(&mut targets)?;
        Ok(targets)
    }

    /// The object's largest displacement (m) while the hand, welded at `grasp` and driven to
    /// `targets`, holds it under gravity along `direction`.
    fn hold(
        &self,
        object: &SceneObject,
        pieces: &[Mesh],
        grasp: &HandState,
        targets: &[f64],
        direction: [f32; 3],
    ) -> Result<f32, ProposerError> {
        let params = SimParams { gravity_direction: direction, ..self.params.sim.clone() };
        let model = self.hand.model();
        let mut world = Tabletop::new(model, pieces, &params)?;
        let joints: Vec<f32> = grasp.joints.iter().map(|&q| q as f32).collect();
        world.place(&convert(*object.pose()), &convert(grasp.root()), &joints)?;
        let fingers: Vec<f32> =
            self.hand.coupling().actuation().finger_joints().iter().map(|&j| targets[j] as f32).collect();
        let mut state = SimState::default();
        // A blown-up world is a grasp that failed, not a failed run.
        let step = |world: &mut Tabletop, state: &mut SimState| match world.step(&[0.0; 6], &fingers) {
            Ok(()) => {
                world.state(state);
                Ok(true)
            }
            Err(SimError::NonFiniteState { .. }) => Ok(false),
            Err(e) => Err(ProposerError::from(e)),
        };
        world.set_gravity(&Vector3::zeros());
        let placed = object.pose().translation.vector.cast::<f32>();
        world.state(&mut state);
        for _ in 0..self.params.close_steps() {
            if !step(&mut world, &mut state)? {
                return Ok(f32::INFINITY);
            }
        }
        // A press that shoves the object out of place is no grasp either.
        let pushed = (state.object.translation.vector - placed).norm();
        if pushed > self.params.max_displacement {
            return Ok(pushed);
        }
        let start = state.object.translation.vector;
        world.set_gravity(&params.gravity_vector());
        let mut largest = 0.0f32;
        for _ in 0..self.params.steps() {
            if !step(&mut world, &mut state)? {
                return Ok(f32::INFINITY);
            }
            largest = largest.max((state.object.translation.vector - start).norm());
            if largest > self.params.max_displacement {
                break;
            }
        }
        Ok(largest)
    }
}

#[cfg(test)]
mod tests;
