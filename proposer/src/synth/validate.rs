//! Grasp validation in the simulator (§A), the way the paper's dataset was validated
//! (DexGraspNet's IsaacGym validator; `SPEC.md`, "Reference settings"): a stiff
//! position-controlled hand (kp 1000) whose root stays fixed, friction 3 on hand and object,
//! each touching link pressed into the object through the joints, then six runs of 100
//! control steps, one per axis gravity direction. Where the defaults differ from the
//! reference's (a 5 mm press instead of 1 mm, closed over 0.25 s without gravity, a finer
//! solve), [`ValidateParams`] says why and `BENCHMARKS.md` has the measurements. A grasp is **valid** when the hand still
//! touches the object at the end of every run, the object goes at most 1 mm into the hand,
//! and the hand stays above the table it was synthesised on (at most 1 cm below z = 0: the
//! validation worlds have no table, and a grasp through it is none a hand can take).
//!
//! The same six runs give a second, stricter figure: a grasp is **held** when, besides the
//! penetration and table checks, the object's frame stays within
//! [`ValidateParams::max_displacement`] of its grasp pose throughout every run. Both verdicts
//! are stored per grasp.
//!
//! The press: a grasp optimised to touch exerts no force, so the finger targets are set past
//! the contacts. Every link with a contact candidate within
//! [`ValidateParams::contact_distance`] of the surface is a touching link; for each finger, the
//! joint change Δq of least norm that moves its deepest touching link's nearest candidate to
//! [`ValidateParams::press_depth`] inside the surface (to first order, through the Jacobian) is
//! added to the finger targets, each joint's change at most [`ValidateParams::max_press`].
//! The motors, stiff and effort-limited, then squeeze with their full effort where the target
//! lies past the object.

use nalgebra::{Isometry3, Point3, Vector3, convert};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unidex_common::hand::HandSdf;
use unidex_common::metrics::{object_penetration, table_penetration};
use unidex_common::objects::Mesh;
use unidex_common::sim::{SimParams, SimState, Tabletop};

use crate::error::ProposerError;
use crate::synth::chain::LinkForces;
use crate::synth::hand::SynthHand;
use crate::synth::object::SceneObject;
use crate::synth::state::{HandState, Tangent};

/// The six gravity directions a grasp must hold against, in the order of
/// [`Validation::touching`] and [`Validation::displacements`]: +x, −x, +y, −y, +z, −z.
pub const GRAVITY_DIRECTIONS: [[f32; 3]; 6] =
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];

/// How grasps are validated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValidateParams {
    /// The validation worlds' physics; `gravity_direction` is overridden by each of
    /// [`GRAVITY_DIRECTIONS`]. Default: the environment's `SimParams::default()` with the
    /// reference validator's differences — no table (the hand alone holds the object), finger
    /// stiffness 1000 N·m/rad, friction 3 on hand and object — and a finer solve (12 solver
    /// iterations of 4 PGS sweeps, against 6 × 1): stiff motors pressing on a free object need
    /// it (valid at scale 0.08: 17 % → 52 %, `BENCHMARKS.md`).
    pub sim: SimParams,
    /// How far inside the object's surface the press puts each touching link's nearest contact
    /// candidate (m). Default 0.005: the reference's 1 mm presses rapier's contacts too
    /// lightly to hold (valid at scale 0.06: 29 % at 1 mm, 52 % at 5 mm, `BENCHMARKS.md`).
    pub press_depth: f64,
    /// The largest change of one joint's target that a press makes (rad). Default 0.3.
    pub max_press: f64,
    /// A link touches when one of its contact candidates is closer to the object than this
    /// (m; inside counts). Default 0.005.
    pub contact_distance: f64,
    /// Control steps over which the finger targets move evenly from the grasp to the pressed
    /// targets with gravity off, before each gravity run. Default 15 (0.25 s). The reference
    /// turns gravity on at once, the targets pressed from the first step; in rapier the stiff
    /// fingers then strike the object and knock it loose (valid at scale 0.06: 15 % → 29 %).
    pub close_steps: usize,
    /// Control steps per gravity direction. Default 100 (1.67 s at 60 Hz), the reference's.
    pub hold_steps: usize,
    /// At the end of a run the hand touches the object when some hand–object contact point is
    /// within this distance (m; inside counts). Default 0.001.
    pub touch_distance: f32,
    /// The held figure's limit: the largest distance the object's frame may move from its
    /// grasp pose in a run (m). Default 0.02.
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
            sim: SimParams {
                table: false,
                finger_stiffness: 1000.0,
                object_friction: 3.0,
                hand_friction: 3.0,
                solver_iterations: 12,
                pgs_iterations: 4,
                ..SimParams::default()
            },
            press_depth: 0.005,
            max_press: 0.3,
            contact_distance: 0.005,
            close_steps: 15,
            hold_steps: 100,
            touch_distance: 0.001,
            max_displacement: 0.02,
            max_penetration: 0.001,
            max_table_penetration: 0.01,
        }
    }
}

impl ValidateParams {
    /// `Ok` when the numbers make sense: finite non-negative depths, distances and limits, at
    /// least one step per run, and simulator parameters a world can be built from.
    pub fn validate(&self) -> Result<(), ProposerError> {
        let bad = |what, problem: String| Err(ProposerError::InvalidParams { what, problem });
        for (what, value) in [
            ("validate.press_depth", self.press_depth),
            ("validate.max_press", self.max_press),
            ("validate.contact_distance", self.contact_distance),
            ("validate.touch_distance", f64::from(self.touch_distance)),
            ("validate.max_displacement", f64::from(self.max_displacement)),
            ("validate.max_penetration", f64::from(self.max_penetration)),
            ("validate.max_table_penetration", f64::from(self.max_table_penetration)),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return bad(what, format!("{value} is not a finite number ≥ 0"));
            }
        }
        if self.hold_steps == 0 {
            return bad("validate.hold_steps", "0: a run needs at least one step".into());
        }
        self.sim.validate()?;
        Ok(())
    }
}

/// The verdict on one grasp.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// Valid, the reference's way: the hand touched the object at the end of every run, and
    /// both penetrations are within their limits.
    pub passed: bool,
    /// Held: the object stayed within `max_displacement` in every run, and both penetrations
    /// are within their limits.
    pub held: bool,
    /// Whether the hand touched the object at the end of the run, per direction of
    /// [`GRAVITY_DIRECTIONS`].
    pub touching: [bool; 6],
    /// The object's largest displacement from its grasp pose per direction (m); a world gone
    /// non-finite reads infinity.
    pub displacements: [f32; 6],
    /// Deepest object surface point inside the hand (m, ≥ 0), by the hand SDF.
    pub penetration: f32,
    /// How far the hand reaches below the table top z = 0 (m, ≥ 0).
    pub table_penetration: f32,
}

/// What one gravity run ends with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GravityRun {
    /// The hand touched the object at the end.
    pub touching: bool,
    /// The object's largest displacement from its grasp pose (m; infinity for a world gone
    /// non-finite).
    pub displacement: f32,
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
        let runs: Vec<GravityRun> = GRAVITY_DIRECTIONS
            .par_iter()
            .map(|&direction| self.run(object, pieces, grasp, &targets, direction, &mut |_, _, _| {}))
            .collect::<Result<_, _>>()?;
        let touching: [bool; 6] = std::array::from_fn(|k| runs[k].touching);
        let displacements: [f32; 6] = std::array::from_fn(|k| runs[k].displacement);
        let clean = penetration <= self.params.max_penetration
            && table_penetration <= self.params.max_table_penetration;
        Ok(Validation {
            passed: clean && touching.iter().all(|&t| t),
            held: clean && displacements.iter().all(|&d| d <= self.params.max_displacement),
            touching,
            displacements,
            penetration,
            table_penetration,
        })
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
        let coupling = self.hand.coupling();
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
        // One row per finger, for its deepest touching link: ∂d/∂q = Jᵀn over the actuated
        // joints (the coupling folded in), and the change of distance it is asked for. Two
        // links of one finger share its joints, and their nearly parallel rows would ask for
        // large opposite joint changes. Links only the root moves have no row: they can push
        // back, not press.
        let links = &self.hand.model().links;
        let finger = |mut l: usize| {
            while let Some(p) = links[l].parent.filter(|&p| p != 0) {
                l = p;
            }
            l
        };
        let mut deepest: Vec<Option<(usize, Candidate)>> = vec![None; links.len()];
        for (link, contact) in nearest.iter().enumerate().filter(|(l, _)| *l != 0) {
            let Some(c) = contact else { continue };
            let slot = &mut deepest[finger(link)];
            if slot.is_none_or(|(_, (d, _, _))| c.0 < d) {
                *slot = Some((link, *c));
            }
        }
        // The fingers share no joint, so the least-norm change is each finger's own:
        // Δq = g (wanted / |g|²).
        let limit = self.params.max_press;
        let mut change = vec![0.0; chain.dof()];
        for (link, (distance, point, normal)) in deepest.into_iter().flatten() {
            let mut forces = LinkForces::new(chain.link_count());
            forces.add(link, &point, &normal);
            let mut gradient = Tangent::zeros(chain.dof());
            chain.pull_back(grasp, &poses, &mut forces, &mut gradient);
            coupling.fold_gradient(&grasp.joints, &mut gradient.joints)?;
            let norm2: f64 = gradient.joints.iter().map(|g| g * g).sum();
            if norm2 > 1e-12 {
                let wanted = -(distance + self.params.press_depth);
                for (c, g) in change.iter_mut().zip(&gradient.joints) {
                    *c += g * wanted / norm2;
                }
            }
        }
        let mut targets = grasp.joints.clone();
        for ((t, d), joint) in targets.iter_mut().zip(&change).zip(&self.hand.model().joints) {
            *t = joint.clamp(*t + d.clamp(-limit, limit));
        }
        coupling.apply(&mut targets)?;
        Ok(targets)
    }

    /// One gravity run: the hand's root fixed at `grasp`, its joints driven to `targets` (from
    /// [`Validator::squeeze_targets`]), `close_steps` without gravity and `hold_steps` with
    /// gravity along `direction`; `observe` sees the world after every control step.
    pub fn run(
        &self,
        object: &SceneObject,
        pieces: &[Mesh],
        grasp: &HandState,
        targets: &[f64],
        direction: [f32; 3],
        observe: &mut dyn FnMut(usize, &Tabletop, &SimState),
    ) -> Result<GravityRun, ProposerError> {
        let params = SimParams { gravity_direction: direction, ..self.params.sim.clone() };
        let model = self.hand.model();
        let mut world = Tabletop::new(model, pieces, &params)?;
        let joints: Vec<f32> = grasp.joints.iter().map(|&q| q as f32).collect();
        world.place(&convert(*object.pose()), &convert(grasp.root()), &joints)?;
        let actuated = self.hand.coupling().actuation().finger_joints();
        let pressed: Vec<f32> = actuated.iter().map(|&j| targets[j] as f32).collect();
        let open: Vec<f32> = actuated.iter().map(|&j| joints[j]).collect();
        let mut fingers = pressed.clone();
        let placed = object.pose().translation.vector.cast::<f32>();
        let mut state = SimState::default();
        let mut displacement = 0.0f32;
        let close = self.params.close_steps;
        world.set_gravity(&Vector3::zeros());
        for step in 0..close + self.params.hold_steps {
            if step < close {
                let t = (step + 1) as f32 / close as f32;
                for ((f, o), p) in fingers.iter_mut().zip(&open).zip(&pressed) {
                    *f = o + (p - o) * t;
                }
            }
            if step == close {
                world.set_gravity(&params.gravity_vector());
            }
            match world.step(&[0.0; 6], &fingers) {
                Ok(()) => world.state(&mut state),
                // A blown-up world is a grasp that failed, not a failed run.
                Err(e) if e.is_step_failure() => {
                    return Ok(GravityRun { touching: false, displacement: f32::INFINITY });
                }
                Err(e) => return Err(e.into()),
            }
            observe(step, &world, &state);
            displacement = displacement.max((state.object.translation.vector - placed).norm());
        }
        let touching = !world.links_touching_object(self.params.touch_distance).is_empty();
        Ok(GravityRun { touching, displacement })
    }
}

#[cfg(test)]
mod tests;
