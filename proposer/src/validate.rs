//! Grasp validation in the simulator (§A): a grasp is valid when it holds the object against
//! gravity from each of the six axis directions and the object goes at most 1 mm into the
//! hand.
//!
//! Each direction gets a fresh rapier world with no table: the hand's root welded at the
//! grasp pose, the object at its grasp pose, gravity turned to that direction. The finger
//! targets are the grasp's joints closed a little further toward the object (DexGraspNet's
//! practice: a grasp optimised to touch exerts no force, so the targets are set slightly
//! inside the object and the position motors press). The object must stay within
//! [`ValidateParams::max_displacement`] of its start for [`ValidateParams::duration`].
//!
//! The closing direction is the one that moves the hand's touching contact candidates into
//! the object fastest: the joint gradient of the summed signed distances of the candidates
//! within [`ValidateParams::contact_distance`] of the surface, scaled so that the joint that
//! moves most moves by [`ValidateParams::squeeze`].

use nalgebra::{Isometry3, convert};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unidex_actor::sim::{SimError, SimParams, SimState, Tabletop};
use unidex_common::hand::HandSdf;
use unidex_common::metrics::object_penetration;
use unidex_common::objects::Mesh;

use crate::chain::LinkForces;
use crate::error::ProposerError;
use crate::hand::SynthHand;
use crate::object::SceneObject;
use crate::state::{HandState, Tangent};

/// The six gravity directions a grasp must hold against, in the order of
/// [`Validation::displacements`]: +x, −x, +y, −y, +z, −z.
pub const GRAVITY_DIRECTIONS: [[f32; 3]; 6] =
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];

/// How grasps are validated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ValidateParams {
    /// The validation worlds' physics; `gravity_direction` is overridden by each of
    /// [`GRAVITY_DIRECTIONS`]. Default: the environment's `SimParams::default()` with
    /// `table: false`, so the hand alone holds the object.
    pub sim: SimParams,
    /// How much further than the grasp the finger targets close (rad): the change of the
    /// joint that changes most; the others change in proportion to how much they move the
    /// touching points into the object. Default 0.2 (a 0.2 N·m press at the default finger
    /// stiffness of 1 N·m/rad).
    pub squeeze: f64,
    /// Contact candidates closer to the object than this (m; inside counts) set the closing
    /// direction. Default 0.005.
    pub contact_distance: f64,
    /// Simulated time per gravity direction (s). Default 1.0.
    pub duration: f32,
    /// Largest distance the object's frame may move from its start while a direction is
    /// simulated (m). Default 0.02.
    pub max_displacement: f32,
    /// Largest depth of the object's surface points inside the hand (m). Default 0.001.
    pub max_penetration: f32,
}

impl Default for ValidateParams {
    fn default() -> Self {
        Self {
            sim: SimParams { table: false, ..SimParams::default() },
            squeeze: 0.2,
            contact_distance: 0.005,
            duration: 1.0,
            max_displacement: 0.02,
            max_penetration: 0.001,
        }
    }
}

impl ValidateParams {
    /// Control steps simulated per direction: `duration` at the simulator's control rate.
    #[must_use]
    pub fn steps(&self) -> usize {
        (self.duration * self.sim.control_hz).round().max(0.0) as usize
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
            ("validate.squeeze", self.squeeze),
            ("validate.contact_distance", self.contact_distance),
            ("validate.duration", f64::from(self.duration)),
            ("validate.max_displacement", f64::from(self.max_displacement)),
            ("validate.max_penetration", f64::from(self.max_penetration)),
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
    /// Held in every direction and penetration within the limit.
    pub passed: bool,
    /// Whether the object stayed in the hand, per direction of [`GRAVITY_DIRECTIONS`].
    pub held: [bool; 6],
    /// The object's largest displacement from its start per direction (m); the simulation of
    /// a direction stops once it is past the limit, and a world gone non-finite reads
    /// infinity.
    pub displacements: [f32; 6],
    /// Deepest object surface point inside the hand (m, ≥ 0), by the hand SDF.
    pub penetration: f32,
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
        let penetration = self.penetration(object, grasp)?;
        let targets = self.squeeze_targets(object, grasp)?;
        let displacements: Vec<f32> = GRAVITY_DIRECTIONS
            .par_iter()
            .map(|&direction| self.hold(object, pieces, grasp, &targets, direction))
            .collect::<Result<_, _>>()?;
        let mut out = Validation { passed: false, held: [false; 6], displacements: [0.0; 6], penetration };
        for (k, d) in displacements.into_iter().enumerate() {
            out.displacements[k] = d;
            out.held[k] = d <= self.params.max_displacement;
        }
        out.passed = out.held.iter().all(|&h| h) && penetration <= self.params.max_penetration;
        Ok(out)
    }

    /// The deepest point of `object`'s surface cloud inside the hand at `grasp` (m).
    pub fn penetration(&self, object: &SceneObject, grasp: &HandState) -> Result<f32, ProposerError> {
        let chain = self.hand.chain();
        let mut poses = vec![Isometry3::identity(); chain.link_count()];
        chain.forward(grasp, &mut poses)?;
        let poses32: Vec<Isometry3<f32>> = poses.iter().map(|p| convert(*p)).collect();
        Ok(object_penetration(&self.sdf, &poses32, object.surface_points())?)
    }

    /// The joint targets that press `grasp` into `object`: the grasp's joints moved along the
    /// closing direction (see the module docs), clamped to the limits and coupled. The grasp's
    /// own joints when no candidate touches.
    pub fn squeeze_targets(
        &self,
        object: &SceneObject,
        grasp: &HandState,
    ) -> Result<Vec<f64>, ProposerError> {
        let chain = self.hand.chain();
        let mut poses = vec![Isometry3::identity(); chain.link_count()];
        chain.forward(grasp, &mut poses)?;
        let mut forces = LinkForces::new(chain.link_count());
        for p in self.hand.contact_pool() {
            let x = poses[p.link] * p.pos;
            let surface = object.signed_distance(&x);
            if surface.distance < self.params.contact_distance {
                forces.add(p.link, &x, &surface.normal);
            }
        }
        let mut gradient = Tangent::zeros(chain.dof());
        chain.pull_back(grasp, &poses, &mut forces, &mut gradient);
        let coupling = self.hand.coupling();
        coupling.fold_gradient(&grasp.joints, &mut gradient.joints)?;
        let largest = gradient.joints.iter().map(|g| g.abs()).fold(0.0, f64::max);
        let mut targets = grasp.joints.clone();
        if largest > 0.0 {
            for ((t, g), joint) in targets.iter_mut().zip(&gradient.joints).zip(&self.hand.model().joints) {
                *t = joint.clamp(*t - self.params.squeeze * g / largest);
            }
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
        let start: Isometry3<f32> = convert(*object.pose());
        world.place(&start, &convert(grasp.root()), &joints)?;
        let fingers: Vec<f32> =
            self.hand.coupling().actuation().finger_joints().iter().map(|&j| targets[j] as f32).collect();
        let mut state = SimState::default();
        let mut largest = 0.0f32;
        for _ in 0..self.params.steps() {
            match world.step(&[0.0; 6], &fingers) {
                Ok(()) => {}
                // A blown-up world is a grasp that failed, not a failed run.
                Err(SimError::NonFiniteState { .. }) => return Ok(f32::INFINITY),
                Err(e) => return Err(e.into()),
            }
            world.state(&mut state);
            largest = largest.max((state.object.translation.vector - start.translation.vector).norm());
            if largest > self.params.max_displacement {
                break;
            }
        }
        Ok(largest)
    }
}

#[cfg(test)]
mod tests;
