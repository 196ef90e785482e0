//! Forward kinematics of a [`HandState`] and the transpose of the hand's geometric Jacobian.
//!
//! Every energy term is a function of world points fixed to links (contacts, keypoints, the
//! hand's lowest points, the hand point an object point sits in). Its gradient with respect to
//! those points is a force per point; [`HandChain::pull_back`] turns the forces into the
//! gradient with respect to the state. For a point p on link L:
//!
//! - root translation: ∂p/∂t = I;
//! - root rotation (world rotation vector ω about the root origin t): ∂p/∂ω·δ = δ × (p − t);
//! - a revolute ancestor joint j with world axis aⱼ through oⱼ: ∂p/∂qⱼ = aⱼ × (p − oⱼ);
//! - a prismatic ancestor joint: ∂p/∂qⱼ = aⱼ.
//!
//! Forces are summed per link as a force and a moment about the world origin, then swept from
//! the leaves to the root, so the cost is one pass over the links however many points there
//! are.

use nalgebra::{Isometry3, Point3, Vector3};
use unidex_common::hand::{HandError, HandModel, JointMotion, Kinematics};

use crate::synth::state::{HandState, Tangent};

/// The hand's kinematic tree in f64: forward kinematics and, from the same joint table, the
/// Jacobian transpose.
#[derive(Clone, Debug)]
pub struct HandChain {
    kinematics: Kinematics<f64>,
}

/// Forces on points fixed to the hand's links (∂E/∂p for each point p), summed per link.
#[derive(Clone, Debug)]
pub struct LinkForces {
    force: Vec<Vector3<f64>>,
    /// Moment about the world origin, Σ p × f.
    moment: Vec<Vector3<f64>>,
}

impl LinkForces {
    /// No forces on a hand of `links` links.
    #[must_use]
    pub fn new(links: usize) -> Self {
        Self { force: vec![Vector3::zeros(); links], moment: vec![Vector3::zeros(); links] }
    }

    /// Removes every force.
    pub fn clear(&mut self) {
        self.force.iter_mut().chain(self.moment.iter_mut()).for_each(|v| *v = Vector3::zeros());
    }

    /// Adds the gradient `f` = ∂E/∂p of the world point `p`, which moves with link `link`.
    pub fn add(&mut self, link: usize, p: &Point3<f64>, f: &Vector3<f64>) {
        self.force[link] += f;
        self.moment[link] += p.coords.cross(f);
    }
}

impl HandChain {
    /// Prepares `model`'s tree.
    #[must_use]
    pub fn new(model: &HandModel) -> Self {
        Self { kinematics: Kinematics::new(model) }
    }

    /// Number of links (poses per hand).
    #[must_use]
    pub fn link_count(&self) -> usize {
        self.kinematics.link_count()
    }

    /// Number of joints.
    #[must_use]
    pub fn dof(&self) -> usize {
        self.kinematics.dof()
    }

    /// World pose of every link for `state` (`poses[l]` for link `l`).
    pub fn forward(&self, state: &HandState, poses: &mut [Isometry3<f64>]) -> Result<(), HandError> {
        self.kinematics.forward(&state.root(), &state.joints, poses)
    }

    /// Adds to `out` the gradient with respect to `state` of the energy whose point gradients
    /// are in `forces`, with `poses` the link poses of `state`. `forces` is used up: it holds
    /// subtree sums afterwards.
    pub fn pull_back(
        &self,
        state: &HandState,
        poses: &[Isometry3<f64>],
        forces: &mut LinkForces,
        out: &mut Tangent,
    ) {
        // Children come after parents, so a reverse sweep sees each subtree complete.
        for l in (0..self.link_count()).rev() {
            let (f, m) = (forces.force[l], forces.moment[l]);
            if let Some((j, motion)) = self.kinematics.motion(l) {
                let pose = &poses[l];
                out.joints[j] += match motion {
                    // a · Σ (p − o) × f: the moment of the subtree's forces about the joint.
                    JointMotion::Rotate(axis) => {
                        (pose.rotation * axis).dot(&(m - pose.translation.vector.cross(&f)))
                    }
                    JointMotion::Translate(axis) => (pose.rotation * axis).dot(&f),
                };
            }
            if let Some(p) = self.kinematics.parent(l) {
                forces.force[p] += f;
                forces.moment[p] += m;
            }
        }
        let (f, m) = (forces.force[0], forces.moment[0]);
        out.translation += f;
        out.rotation += m - state.translation.cross(&f);
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::synth::test_support::{random_state, tangent_basis};

    /// The pulled-back gradient of E = g · p for one point p on each link matches central
    /// differences of p along every state direction.
    #[test]
    fn jacobian_transpose_matches_finite_differences() {
        let model = HandModel::shadow_hand();
        let chain = HandChain::new(&model);
        let rng = &mut ChaCha8Rng::seed_from_u64(3);
        let state = random_state(&model, rng);
        let n = chain.link_count();
        let mut poses = vec![Isometry3::identity(); n];
        chain.forward(&state, &mut poses).unwrap();
        let local = Point3::new(0.004, -0.007, 0.013);
        let g = Vector3::new(0.3, -0.8, 0.5);
        for link in 0..n {
            let mut forces = LinkForces::new(n);
            forces.add(link, &(poses[link] * local), &g);
            let mut grad = Tangent::zeros(chain.dof());
            chain.pull_back(&state, &poses, &mut forces, &mut grad);
            let eps = 1e-6;
            let value = |s: &HandState| {
                let mut p = vec![Isometry3::identity(); n];
                chain.forward(s, &mut p).unwrap();
                g.dot(&(p[link] * local).coords)
            };
            for (k, analytic) in grad.iter().enumerate() {
                let (mut plus, mut minus) = (state.clone(), state.clone());
                plus.retract(&tangent_basis(chain.dof(), k, eps));
                minus.retract(&tangent_basis(chain.dof(), k, -eps));
                let numeric = (value(&plus) - value(&minus)) / (2.0 * eps);
                assert!(
                    (numeric - analytic).abs() < 1e-7,
                    "link {link} component {k}: {numeric} vs {analytic}"
                );
            }
        }
    }
}
