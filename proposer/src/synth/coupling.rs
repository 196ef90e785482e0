//! The hand's joint couplings in synthesis: the simulator's fingers drive each ShadowHand J0
//! from its J1 through the tendon (J0 = 1.14·J1, clamped), so a grasp whose J0 is optimised
//! freely is a pose the simulated hand cannot take.
//!
//! Synthesis therefore optimises the leaders only: after every move the followers are
//! recomputed from their leaders ([`Coupling::apply`]), and the energy gradient of each
//! follower is added into its leader by the chain rule ([`Coupling::fold_gradient`]). Both go
//! through [`Actuation::expand`], the map the simulator itself uses, so the ratio, offset and
//! clamp live in one place (the URDF's `mimic` tags as `Actuation` reads them).

use unidex_common::hand::{Actuation, ActuatorTarget, HandError, HandModel};

/// Half-width of the central difference that takes the coupling's slope from
/// [`Actuation::expand`] (rad or m). The map is affine between its clamps, so the difference is
/// exact there up to rounding (~1e-10 relative); within this of a clamp it is a partial slope.
const SLOPE_STEP: f64 = 1e-6;

/// The couplings of one hand, as synthesis applies them.
#[derive(Clone, Debug)]
pub struct Coupling {
    actuation: Actuation,
    /// Every coupled joint with its leader: `(follower, leader)`, joint indices.
    followers: Vec<(usize, usize)>,
}

impl Coupling {
    /// The couplings of `model`, read from its actuators.
    pub fn new(model: &HandModel) -> Result<Self, HandError> {
        let actuation = Actuation::new(model);
        let mut followers = Vec::new();
        for actuator in &actuation.actuators {
            if let ActuatorTarget::Joint(leader) = actuator.target {
                for name in &actuator.drives_also {
                    followers.push((model.joint_index(name)?, leader));
                }
            }
        }
        Ok(Self { actuation, followers })
    }

    /// The joints that follow another, with their leaders: `(follower, leader)`.
    #[must_use]
    pub fn followers(&self) -> &[(usize, usize)] {
        &self.followers
    }

    /// The actuation the couplings come from.
    #[must_use]
    pub fn actuation(&self) -> &Actuation {
        &self.actuation
    }

    /// The finger commands (one per actuated joint, [`Actuation`] order) of `joints`.
    #[must_use]
    pub fn fingers(&self, joints: &[f64]) -> Vec<f64> {
        self.actuation.finger_joints().iter().map(|&j| joints[j]).collect()
    }

    /// Sets every follower of `joints` from its leader; the leaders stay as they are.
    pub fn apply(&self, joints: &mut [f64]) -> Result<(), HandError> {
        let fingers = self.check(joints)?;
        self.actuation.expand(&fingers, joints)
    }

    /// Adds the gradient of each follower in `grad` into its leader, times the coupling's
    /// slope at `joints` (0 where the follower is clamped), and zeroes the follower's: the
    /// gradient of E(couple(q)) from the gradient of E at the coupled q.
    pub fn fold_gradient(&self, joints: &[f64], grad: &mut [f64]) -> Result<(), HandError> {
        if grad.len() != joints.len() {
            return Err(HandError::Shape { what: "joint gradient", expected: joints.len(), got: grad.len() });
        }
        let slopes = self.slopes(joints)?;
        for (&(follower, leader), slope) in self.followers.iter().zip(slopes) {
            grad[leader] += slope * grad[follower];
            grad[follower] = 0.0;
        }
        Ok(())
    }

    /// The largest |follower − coupled(leader)| in `joints` (rad or m): 0 for a coupled pose.
    pub fn violation(&self, joints: &[f64]) -> Result<f64, HandError> {
        let mut coupled = joints.to_vec();
        self.apply(&mut coupled)?;
        Ok(self.followers.iter().map(|&(f, _)| (joints[f] - coupled[f]).abs()).fold(0.0, f64::max))
    }

    /// ∂follower/∂leader at `joints`, one per follower, by a central difference of
    /// [`Actuation::expand`]. Each follower depends on its own leader alone, so moving every
    /// command at once gives all the slopes from two expansions.
    fn slopes(&self, joints: &[f64]) -> Result<Vec<f64>, HandError> {
        let fingers = self.check(joints)?;
        let moved = |by: f64| -> Result<Vec<f64>, HandError> {
            let commands: Vec<f64> = fingers.iter().map(|c| c + by).collect();
            let mut out = vec![0.0; joints.len()];
            self.actuation.expand(&commands, &mut out)?;
            Ok(out)
        };
        let (plus, minus) = (moved(SLOPE_STEP)?, moved(-SLOPE_STEP)?);
        Ok(self.followers.iter().map(|&(f, _)| (plus[f] - minus[f]) / (2.0 * SLOPE_STEP)).collect())
    }

    /// The finger commands of `joints`, after checking its length against the hand.
    fn check(&self, joints: &[f64]) -> Result<Vec<f64>, HandError> {
        let dof = self.actuation.finger_joints().len() + self.followers.len();
        if joints.len() != dof {
            return Err(HandError::Shape { what: "joint values", expected: dof, got: joints.len() });
        }
        Ok(self.fingers(joints))
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn the_shadow_hand_couples_four_distal_joints() {
        let model = HandModel::shadow_hand();
        let coupling = Coupling::new(&model).unwrap();
        let names: Vec<(&str, &str)> = coupling
            .followers()
            .iter()
            .map(|&(f, l)| (model.joints[f].name.as_str(), model.joints[l].name.as_str()))
            .collect();
        assert_eq!(names, [("FFJ0", "FFJ1"), ("MFJ0", "MFJ1"), ("RFJ0", "RFJ1"), ("LFJ0", "LFJ1")]);
    }

    /// Applying sets J0 = 1.14·J1 (clamped to J0's range) and leaves the leaders alone; the
    /// slopes are the URDF's 1.14 in the linear part and 0 in the clamp.
    #[test]
    fn apply_couples_and_the_slope_is_the_mimic_ratio() {
        let model = HandModel::shadow_hand();
        let coupling = Coupling::new(&model).unwrap();
        let mut joints = model.sample_joints(&mut ChaCha8Rng::seed_from_u64(1));
        let (ff1, ff0) = (model.joint_index("FFJ1").unwrap(), model.joint_index("FFJ0").unwrap());
        let (mf1, mf0) = (model.joint_index("MFJ1").unwrap(), model.joint_index("MFJ0").unwrap());
        joints[ff1] = 0.5;
        joints[mf1] = 1.5; // 1.14 · 1.5 = 1.71 > the 1.571 limit of MFJ0
        let before = joints.clone();
        assert!(coupling.violation(&joints).unwrap() > 0.0);
        coupling.apply(&mut joints).unwrap();
        assert!((joints[ff0] - 0.57).abs() < 1e-12);
        assert!((joints[mf0] - model.joints[mf0].upper).abs() < 1e-12);
        for &j in coupling.actuation().finger_joints() {
            assert_eq!(joints[j], before[j]);
        }
        assert_eq!(coupling.violation(&joints).unwrap(), 0.0);

        let mut grad = vec![0.0; joints.len()];
        grad[ff0] = 1.0;
        grad[mf0] = 1.0;
        grad[ff1] = 0.25;
        coupling.fold_gradient(&joints, &mut grad).unwrap();
        assert!((grad[ff1] - (0.25 + 1.14)).abs() < 1e-8, "{}", grad[ff1]);
        assert!(grad[mf1].abs() < 1e-8, "clamped: {}", grad[mf1]);
        assert_eq!((grad[ff0], grad[mf0]), (0.0, 0.0));
    }

    #[test]
    fn wrong_lengths_are_refused() {
        let model = HandModel::shadow_hand();
        let coupling = Coupling::new(&model).unwrap();
        let err = coupling.apply(&mut [0.0; 18]).unwrap_err().to_string();
        assert!(err.contains("22") && err.contains("18"), "{err}");
        let err = coupling.fold_gradient(&[0.0; 22], &mut [0.0; 21]).unwrap_err().to_string();
        assert!(err.contains("joint gradient"), "{err}");
    }
}
