//! [`GoalsMsg`]: grasp goals for one object, as the proposer answers them.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::MsgError;
use super::envelope::{Array, Envelope};
use crate::env::Goal;

const SCHEMA: &str = "unidex.goals";

/// Goals for the object `object`: per goal the hand root pose in the object frame
/// (`translation` G×3, `rotation` G×4 as w, x, y, z) and the joint angles (`joints` G×J).
#[derive(Clone, Debug, PartialEq)]
pub struct GoalsMsg {
    /// The object's id.
    pub object: String,
    /// The goals.
    pub goals: Vec<Goal>,
}

impl GoalsMsg {
    /// The message bytes. All goals must have the same number of joints.
    pub fn encode(&self) -> Result<Vec<u8>, MsgError> {
        let g = self.goals.len();
        let j = self.goals.first().map_or(0, |goal| goal.joints.len());
        if let Some(bad) = self.goals.iter().position(|goal| goal.joints.len() != j) {
            return Err(MsgError::Shape {
                schema: SCHEMA,
                tensor: "joints".into(),
                expected: format!("{j} joints per goal"),
                found: format!("{} in goal {bad}", self.goals[bad].joints.len()),
            });
        }
        let translation =
            self.goals.iter().flat_map(|goal| goal.root_in_object.translation.vector.iter().copied());
        let rotation = self.goals.iter().flat_map(|goal| {
            let q = goal.root_in_object.rotation;
            [q.w, q.i, q.j, q.k]
        });
        Envelope::new(SCHEMA)
            .field("object", &self.object)
            .array("translation", Array::F32 { shape: vec![g, 3], data: translation.collect() })
            .array("rotation", Array::F32 { shape: vec![g, 4], data: rotation.collect() })
            .array(
                "joints",
                Array::F32 {
                    shape: vec![g, j],
                    data: self.goals.iter().flat_map(|goal| goal.joints.iter().copied()).collect(),
                },
            )
            .encode()
    }

    /// Reads a goals message (rotations are renormalised).
    pub fn decode(bytes: &[u8]) -> Result<Self, MsgError> {
        let m = Envelope::open(bytes, SCHEMA)?;
        let shape = m.shape("joints")?;
        let (g, j) = match shape[..] {
            [g, j] => (g, j),
            _ => return Err(MsgError::Field { schema: SCHEMA, field: "joints".into() }),
        };
        let t = m.f32s("translation", &[g, 3])?;
        let r = m.f32s("rotation", &[g, 4])?;
        let joints = m.f32s("joints", &[g, j])?;
        let goals = (0..g)
            .map(|i| Goal {
                root_in_object: Isometry3::from_parts(
                    Translation3::new(t[3 * i], t[3 * i + 1], t[3 * i + 2]),
                    UnitQuaternion::from_quaternion(Quaternion::new(
                        r[4 * i],
                        r[4 * i + 1],
                        r[4 * i + 2],
                        r[4 * i + 3],
                    )),
                ),
                joints: joints[i * j..(i + 1) * j].to_vec(),
            })
            .collect();
        Ok(Self { object: m.field("object")?, goals })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let goal = Goal {
            root_in_object: Isometry3::from_parts(
                Translation3::new(0.1, -0.2, 0.3),
                UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            ),
            joints: vec![0.5; 22],
        };
        let msg = GoalsMsg { object: "box-000-s0.10".into(), goals: vec![goal.clone(), goal] };
        let back = GoalsMsg::decode(&msg.encode().unwrap()).unwrap();
        assert_eq!(back.object, msg.object);
        assert!(
            (back.goals[1].root_in_object.translation.vector
                - msg.goals[1].root_in_object.translation.vector)
                .norm()
                < 1e-7
        );
        assert!(back.goals[0].root_in_object.rotation.angle_to(&msg.goals[0].root_in_object.rotation) < 1e-6);
    }
}
