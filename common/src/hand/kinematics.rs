//! Forward kinematics on the CPU, in f32 or f64, one hand or a batch.
//!
//! A hand state is a root pose (the six floating degrees of freedom) plus one value per movable
//! joint, all joints independent: couplings are applied by [`crate::hand::Actuation`] before
//! the state reaches here.

use nalgebra::{Isometry3, Point3, RealField, Translation3, Unit, UnitQuaternion, Vector3, convert};
use rayon::prelude::*;

use super::HandError;
use super::error::check_len as check;
use super::model::{HandModel, JointKind};
use super::points::LinkPoint;

/// The hand's kinematic tree in scalar type `T`, ready to evaluate.
#[derive(Clone, Debug)]
pub struct Kinematics<T: RealField + Copy> {
    links: Vec<LinkFrame<T>>,
    dof: usize,
}

#[derive(Clone, Debug)]
struct LinkFrame<T: RealField + Copy> {
    parent: Option<usize>,
    origin: Isometry3<T>,
    motion: Option<(usize, JointMotion<T>)>,
}

/// How a joint moves its child link, in the child's frame: what forward kinematics applies
/// and what a Jacobian differentiates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointMotion<T: RealField + Copy> {
    /// A rotation by the joint value (rad) about this unit axis.
    Rotate(Unit<Vector3<T>>),
    /// A translation by the joint value (m) along this unit axis.
    Translate(Vector3<T>),
}

/// Below this many hand states a batch runs on the calling thread: splitting costs more.
const PARALLEL_MIN_BATCH: usize = 64;

impl<T: RealField + Copy> Kinematics<T> {
    /// Prepares the model's tree for evaluation in `T`.
    pub fn new(model: &HandModel) -> Self {
        let links = model
            .links
            .iter()
            .map(|l| LinkFrame {
                parent: l.parent,
                origin: convert(l.origin),
                motion: l.joint.map(|j| {
                    let joint = &model.joints[j];
                    let axis: Unit<Vector3<T>> = Unit::new_unchecked(convert(joint.axis.into_inner()));
                    let motion = match joint.kind {
                        JointKind::Revolute | JointKind::Continuous => JointMotion::Rotate(axis),
                        JointKind::Prismatic => JointMotion::Translate(axis.into_inner()),
                    };
                    (j, motion)
                }),
            })
            .collect();
        Self { links, dof: model.dof() }
    }

    /// Number of links (poses per hand state).
    pub fn link_count(&self) -> usize {
        self.links.len()
    }

    /// Number of joint values per hand state.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Link `link`'s parent (`None` for the root). Parents come before their children.
    pub fn parent(&self, link: usize) -> Option<usize> {
        self.links[link].parent
    }

    /// How link `link` moves relative to its parent: its joint's index and motion (`None`
    /// for a fixed link or the root).
    pub fn motion(&self, link: usize) -> Option<(usize, JointMotion<T>)> {
        self.links[link].motion
    }

    /// World pose of every link of one hand: `out[l]` for link `l`.
    pub fn forward(
        &self,
        root: &Isometry3<T>,
        joints: &[T],
        out: &mut [Isometry3<T>],
    ) -> Result<(), HandError> {
        check("joints", self.dof, joints.len())?;
        check("link poses", self.links.len(), out.len())?;
        self.forward_unchecked(root, joints, out);
        Ok(())
    }

    fn forward_unchecked(&self, root: &Isometry3<T>, joints: &[T], out: &mut [Isometry3<T>]) {
        for (l, link) in self.links.iter().enumerate() {
            let base = match link.parent {
                Some(p) => out[p] * link.origin,
                None => root * link.origin,
            };
            out[l] = match link.motion {
                None => base,
                Some((j, JointMotion::Rotate(axis))) => {
                    base * UnitQuaternion::from_axis_angle(&axis, joints[j])
                }
                Some((j, JointMotion::Translate(axis))) => base * Translation3::from(axis * joints[j]),
            };
        }
    }

    /// World poses for a batch of B hands: `roots` has B poses, `joints` B×dof values (row per
    /// hand), `out` B×links poses. Large batches are spread over rayon's pool.
    pub fn forward_batch(
        &self,
        roots: &[Isometry3<T>],
        joints: &[T],
        out: &mut [Isometry3<T>],
    ) -> Result<(), HandError> {
        let b = roots.len();
        check("joints (batch × dof)", b * self.dof, joints.len())?;
        check("link poses (batch × links)", b * self.links.len(), out.len())?;
        let links = self.links.len();
        let one = |(i, poses): (usize, &mut [Isometry3<T>])| {
            self.forward_unchecked(&roots[i], &joints[i * self.dof..i * self.dof + self.dof], poses);
        };
        if b >= PARALLEL_MIN_BATCH {
            out.par_chunks_mut(links).enumerate().for_each(one);
        } else {
            out.chunks_mut(links).enumerate().for_each(one);
        }
        Ok(())
    }
}

/// Places link-frame points in the world given one hand's link poses.
pub fn points_in_world<T: RealField + Copy>(
    poses: &[Isometry3<T>],
    points: &[LinkPoint],
    out: &mut Vec<Point3<T>>,
) {
    out.clear();
    out.extend(points.iter().map(|p| poses[p.link] * convert::<_, Point3<T>>(p.pos)));
}
