//! The actuators: six root degrees of freedom plus one motor per joint that is not coupled.
//!
//! For the ShadowHand that is 6 + 18 = 24 (§C.1 "Action Space"): the four distal joints J0
//! follow J1 through the tendon, so the policy never commands them. [`Actuation::expand`] turns
//! the 18 finger commands into the 22 joint values that kinematics and physics use.

use nalgebra::RealField;
use serde::Serialize;

use super::HandError;
use super::model::{HandModel, ROOT_DOF_NAMES};

/// What an actuator drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "index")]
pub enum ActuatorTarget {
    /// Root translation along world axis 0..3 (x, y, z).
    RootTranslation(usize),
    /// Root rotation about world axis 0..3 (x, y, z).
    RootRotation(usize),
    /// A finger joint (index into [`HandModel::joints`]).
    Joint(usize),
}

/// One actuator.
#[derive(Clone, Debug, Serialize)]
pub struct Actuator {
    /// `root_x`.. for the root, the joint name for fingers.
    pub name: String,
    /// What it drives.
    pub target: ActuatorTarget,
    /// Joints that follow this one through a coupling (names).
    pub drives_also: Vec<String>,
}

/// The actuator list of a hand and the map from finger commands to joint values.
#[derive(Clone, Debug)]
pub struct Actuation {
    /// Root actuators first (6), then one per uncoupled joint in joint order.
    pub actuators: Vec<Actuator>,
    /// For each finger actuator, its joint.
    finger_joints: Vec<usize>,
    /// For each joint, where its value comes from.
    sources: Vec<Source>,
}

/// A joint's value: its finger actuator's command, through a coupling if it follows another.
#[derive(Clone, Copy, Debug)]
struct Source {
    actuator: usize,
    coupling: Option<Coupling>,
}

#[derive(Clone, Copy, Debug)]
struct Coupling {
    multiplier: f64,
    offset: f64,
    lower: f64,
    upper: f64,
}

impl Actuation {
    /// The actuators of `model`.
    pub fn new(model: &HandModel) -> Self {
        let mut actuators: Vec<Actuator> = ROOT_DOF_NAMES
            .iter()
            .enumerate()
            .map(|(i, name)| Actuator {
                name: (*name).to_owned(),
                target: if i < 3 {
                    ActuatorTarget::RootTranslation(i)
                } else {
                    ActuatorTarget::RootRotation(i - 3)
                },
                drives_also: Vec::new(),
            })
            .collect();
        let finger_joints: Vec<usize> =
            model.joints.iter().enumerate().filter(|(_, j)| j.mimic.is_none()).map(|(i, _)| i).collect();
        for &j in &finger_joints {
            let drives_also = model
                .joints
                .iter()
                .filter(|f| f.mimic.is_some_and(|m| m.leader == j))
                .map(|f| f.name.clone())
                .collect();
            actuators.push(Actuator {
                name: model.joints[j].name.clone(),
                target: ActuatorTarget::Joint(j),
                drives_also,
            });
        }
        let sources = model
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                let leader = joint.mimic.map_or(j, |m| m.leader);
                let actuator = finger_joints
                    .iter()
                    .position(|&f| f == leader)
                    .expect("URDF loading checks that a mimic follows an actuated joint");
                let coupling = joint.mimic.map(|m| Coupling {
                    multiplier: m.multiplier,
                    offset: m.offset,
                    lower: joint.lower,
                    upper: joint.upper,
                });
                Source { actuator, coupling }
            })
            .collect();
        Self { actuators, finger_joints, sources }
    }

    /// Number of actuators (24 for the ShadowHand).
    pub fn len(&self) -> usize {
        self.actuators.len()
    }

    /// Whether there are no actuators (never: the root always has six).
    pub fn is_empty(&self) -> bool {
        self.actuators.is_empty()
    }

    /// Number of finger actuators (18 for the ShadowHand).
    pub fn finger_count(&self) -> usize {
        self.finger_joints.len()
    }

    /// The joint each finger actuator drives, in actuator order.
    pub fn finger_joints(&self) -> &[usize] {
        &self.finger_joints
    }

    /// Joint values from finger commands: each actuated joint takes its command, each coupled
    /// joint `multiplier · leader + offset`, clamped to its own range (1.14 · J1 can exceed the
    /// J0 range near full flexion).
    pub fn expand<T: RealField + Copy>(&self, finger: &[T], joints: &mut [T]) -> Result<(), HandError> {
        if finger.len() != self.finger_joints.len() {
            return Err(HandError::Shape {
                what: "finger commands",
                expected: self.finger_joints.len(),
                got: finger.len(),
            });
        }
        if joints.len() != self.sources.len() {
            return Err(HandError::Shape {
                what: "joint values",
                expected: self.sources.len(),
                got: joints.len(),
            });
        }
        for (value, source) in joints.iter_mut().zip(&self.sources) {
            let command = finger[source.actuator];
            *value = match source.coupling {
                None => command,
                Some(c) => (command * nalgebra::convert(c.multiplier) + nalgebra::convert(c.offset))
                    .clamp(nalgebra::convert(c.lower), nalgebra::convert(c.upper)),
            };
        }
        Ok(())
    }
}
