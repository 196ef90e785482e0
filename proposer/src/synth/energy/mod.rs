//! The grasp energy of §A, eq. 1:
//! E = E_fc + w_dis·E_dis + w_pen·E_pen + w_tpen·E_tpen + w_joints·E_joints + w_spen·E_spen,
//! plus one term of ours, w_hpen·E_hpen (the fingers inside the object: `hand_penetration.rs`
//! says why; off by default, as in eq. 1), with its gradient with respect to the whole
//! [`HandState`].
//!
//! | file | terms |
//! |---|---|
//! | `contact.rs` | E_fc (force closure) and E_dis (contact distance): both read the contacts' projections |
//! | `penetration.rs` | E_pen: object surface points inside the hand |
//! | `hand_penetration.rs` | E_hpen: the hand's finger balls inside the object |
//! | `table.rs` | E_tpen: the hand below the table plane z = 0 |
//! | `self_penetration.rs` | E_spen: keypoints of different fingers closer than 2 cm |
//! | `limits.rs` | E_joints: joint-limit violation |
//!
//! Every point term adds its gradient as forces on link points ([`LinkForces`]); one
//! [`HandChain::pull_back`] turns them into the state gradient.
//!
//! [`HandChain::pull_back`]: crate::synth::chain::HandChain::pull_back

mod contact;
mod hand_penetration;
mod limits;
mod penetration;
mod self_penetration;
mod table;

use nalgebra::{Isometry3, Point3, Vector3, convert};
use serde::{Deserialize, Serialize};
use unidex_common::hand::HandError;

use crate::error::ProposerError;
use crate::synth::chain::LinkForces;
use crate::synth::hand::SynthHand;
use crate::synth::object::{ContactNormal, SceneObject};
use crate::synth::state::{HandState, Tangent};

pub use self_penetration::SELF_PENETRATION_DISTANCE;

/// The weights of eq. 1 and of E_hpen. Defaults are UniDexGrasp's (DexGraspNet's plus the
/// table term), and E_hpen off, as eq. 1 has it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnergyWeights {
    /// On E_fc. Eq. 1 has none, i.e. 1; a field so ablations can turn it off. Default 1.
    pub fc: f64,
    /// On E_dis (per m of contact distance). Default 100.
    pub dis: f64,
    /// On E_pen (per m of penetration, summed over the object points). Default 100.
    pub pen: f64,
    /// On E_tpen (per m below the table, summed over the hand's primitives). Default 40.
    pub tpen: f64,
    /// On E_joints (per rad beyond a limit). Default 1.
    pub joints: f64,
    /// On E_spen (per m of keypoint overlap). Default 10.
    pub spen: f64,
    /// On E_hpen (per m of finger-ball depth inside the object, summed over the balls). Not in
    /// eq. 1: default 0; the `enveloping` preset's 100, as `pen`.
    pub hpen: f64,
}

impl Default for EnergyWeights {
    fn default() -> Self {
        Self { fc: 1.0, dis: 100.0, pen: 100.0, tpen: 40.0, joints: 1.0, spen: 10.0, hpen: 0.0 }
    }
}

/// The unweighted terms of one evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyTerms {
    /// ‖Σ nᵢ‖² + ‖Σ nᵢ × (xᵢ − c)‖²: the net wrench of the unit contact (shading) normals.
    pub fc: f64,
    /// Σ |signed distance of each contact to the object| (m).
    pub dis: f64,
    /// Σ depth of the object's surface points inside the hand (m).
    pub pen: f64,
    /// Σ depth of the hand's collision primitives below z = 0 (m).
    pub tpen: f64,
    /// Σ distance of the joints beyond their limits (rad or m).
    pub joints: f64,
    /// Σ over ordered keypoint pairs of max(0, 0.02 − distance) (m).
    pub spen: f64,
    /// Σ over the hand's finger balls of their depth inside the object (m).
    pub hpen: f64,
}

/// How many terms the energy has.
pub const TERM_COUNT: usize = 7;

impl EnergyTerms {
    /// The terms' names, in the order of [`EnergyTerms::values`]: the columns of a dataset
    /// file's `energy` tensor and the keys of the synthesis summary.
    pub const NAMES: [&'static str; TERM_COUNT] = ["fc", "dis", "pen", "tpen", "joints", "spen", "hpen"];

    /// The terms in the order of [`EnergyTerms::NAMES`].
    #[must_use]
    pub fn values(&self) -> [f64; TERM_COUNT] {
        [self.fc, self.dis, self.pen, self.tpen, self.joints, self.spen, self.hpen]
    }

    /// The weighted sum, eq. 1 plus E_hpen.
    #[must_use]
    pub fn total(&self, w: &EnergyWeights) -> f64 {
        w.fc * self.fc
            + w.dis * self.dis
            + w.pen * self.pen
            + w.tpen * self.tpen
            + w.joints * self.joints
            + w.spen * self.spen
            + w.hpen * self.hpen
    }
}

/// The energy of grasps of one hand on one object.
pub struct Energy<'a> {
    hand: &'a SynthHand,
    object: &'a SceneObject,
    weights: EnergyWeights,
}

/// Scratch memory for [`Energy::evaluate`]: one per thread, reused across evaluations.
pub struct Workspace {
    poses: Vec<Isometry3<f64>>,
    poses32: Vec<Isometry3<f32>>,
    forces: LinkForces,
    points: Vec<Point3<f64>>,
    grads: Vec<Vector3<f64>>,
    normals: Vec<ContactNormal>,
    penetration: penetration::Scratch,
}

impl Workspace {
    /// Scratch for `hand` (on any object).
    #[must_use]
    pub fn new(hand: &SynthHand) -> Self {
        let links = hand.chain().link_count();
        Self {
            poses: vec![Isometry3::identity(); links],
            poses32: vec![Isometry3::identity(); links],
            forces: LinkForces::new(links),
            points: Vec::new(),
            grads: Vec::new(),
            normals: Vec::new(),
            penetration: penetration::Scratch::default(),
        }
    }
}

impl<'a> Energy<'a> {
    /// The energy of `hand` grasping `object` with `weights`.
    #[must_use]
    pub fn new(hand: &'a SynthHand, object: &'a SceneObject, weights: EnergyWeights) -> Self {
        Self { hand, object, weights }
    }

    /// The hand.
    #[must_use]
    pub fn hand(&self) -> &'a SynthHand {
        self.hand
    }

    /// The object.
    #[must_use]
    pub fn object(&self) -> &'a SceneObject {
        self.object
    }

    /// The weights.
    #[must_use]
    pub fn weights(&self) -> &EnergyWeights {
        &self.weights
    }

    /// The terms for `state` with contacts at `contacts` (indices into
    /// [`SynthHand::contact_pool`]); `grad`, when given, is overwritten with the gradient of
    /// the weighted total with respect to `state`.
    ///
    /// E_fc reads the object's shading normals ([`SceneObject::contact`]), which turn as a
    /// contact slides over a curved surface: a mesh's face normals are piecewise constant, so
    /// held fixed (as in DexGraspNet) they leave the net force of a ball's contacts without a
    /// gradient.
    pub fn evaluate(
        &self,
        state: &HandState,
        contacts: &[usize],
        ws: &mut Workspace,
        grad: Option<&mut Tangent>,
    ) -> Result<EnergyTerms, ProposerError> {
        let (hand, w) = (self.hand, &self.weights);
        let dof = hand.chain().dof();
        if let Some(g) = &grad
            && g.joints.len() != dof
        {
            return Err(
                HandError::Shape { what: "gradient joints", expected: dof, got: g.joints.len() }.into()
            );
        }
        let pool = hand.contact_pool();
        if let Some(&index) = contacts.iter().find(|&&i| i >= pool.len()) {
            return Err(ProposerError::ContactIndex { index, pool: pool.len() });
        }
        hand.chain().forward(state, &mut ws.poses)?;
        for (p32, p) in ws.poses32.iter_mut().zip(&ws.poses) {
            *p32 = convert(*p);
        }
        ws.forces.clear();

        let contact_points = contacts.iter().map(|&i| pool[i]);
        world_points(&ws.poses, contact_points.clone(), &mut ws.points);
        let (dis, fc) =
            contact::contact_terms(self.object, &ws.points, &mut ws.normals, &mut ws.grads, w.dis, w.fc);
        add_forces(&mut ws.forces, contact_points, &ws.points, &ws.grads);

        let pen = penetration::penetration(
            hand,
            self.object,
            &ws.poses32,
            w.pen,
            &mut ws.forces,
            &mut ws.penetration,
        )?;
        let hpen = hand_penetration::hand_penetration(hand, self.object, &ws.poses, w.hpen, &mut ws.forces);
        let tpen = table::table_penetration(hand.model(), &ws.poses, w.tpen, &mut ws.forces);

        let keypoints = hand.keypoints().iter().copied();
        world_points(&ws.poses, keypoints.clone(), &mut ws.points);
        let spen = self_penetration::self_penetration(&ws.points, &mut ws.grads, w.spen);
        add_forces(&mut ws.forces, keypoints, &ws.points, &ws.grads);

        let joints = match grad {
            Some(g) => {
                g.set_zero();
                let joints = limits::joint_limits(hand.model(), &state.joints, w.joints, Some(&mut g.joints));
                hand.chain().pull_back(state, &ws.poses, &mut ws.forces, g);
                joints
            }
            None => limits::joint_limits(hand.model(), &state.joints, w.joints, None),
        };
        Ok(EnergyTerms { fc, dis, pen, tpen, joints, spen, hpen })
    }
}

fn world_points(
    poses: &[Isometry3<f64>],
    points: impl Iterator<Item = unidex_common::hand::LinkPoint>,
    out: &mut Vec<Point3<f64>>,
) {
    out.clear();
    out.extend(points.map(|p| poses[p.link] * p.pos));
}

fn add_forces(
    forces: &mut LinkForces,
    points: impl Iterator<Item = unidex_common::hand::LinkPoint>,
    world: &[Point3<f64>],
    grads: &[Vector3<f64>],
) {
    for ((p, x), g) in points.zip(world).zip(grads) {
        forces.add(p.link, x, g);
    }
}

#[cfg(test)]
mod tests;
