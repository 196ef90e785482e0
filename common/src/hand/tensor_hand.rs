//! The differentiable hand: forward kinematics and the hand SDF as candle tensor operations,
//! batched over B hand states, with gradients to the root pose, the joints and the points.
//!
//! Built from the same [`HandModel`] as the CPU [`crate::hand::Kinematics`] and
//! [`crate::hand::HandSdf`] (tests hold them to agree), for grasp synthesis and the proposal
//! models, which need gradients. Row-vector convention: a world point is `p · Rᵀ + t`.

use candle_core::{D, DType, Device, Tensor};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use super::HandError;
use super::model::{HandModel, JointKind, Primitive};
use super::points::LinkPoint;

/// The hand's constants as tensors on one device, in one dtype (f32 or f64).
#[derive(Clone, Debug)]
pub struct TensorHand {
    links: Vec<TensorLink>,
    shapes: Vec<TensorShape>,
    dof: usize,
    device: Device,
    dtype: DType,
}

#[derive(Clone, Debug)]
struct TensorLink {
    parent: Option<usize>,
    /// Origin rotation (3, 3) and translation (3, 1) in the parent frame.
    rotation: Tensor,
    translation: Tensor,
    motion: Option<(usize, TensorMotion)>,
}

#[derive(Clone, Debug)]
enum TensorMotion {
    /// Rodrigues: R(q) = I + sin q · K + (1 − cos q) · K², with K the axis' cross matrix.
    Rotate { identity: Tensor, k: Tensor, k2: Tensor },
    /// Translation `q · axis`, axis as a (1, 3) row.
    Translate { axis: Tensor },
}

#[derive(Clone, Debug)]
struct TensorShape {
    link: usize,
    kind: ShapeKind,
}

#[derive(Clone, Debug)]
enum ShapeKind {
    Sphere {
        center: Tensor,
        radius: f64,
    },
    Capsule {
        a: Tensor,
        axis: Tensor,
        inv_len2: f64,
        radius: f64,
    },
    /// Points enter the shape frame as `(p − center) · rotation`.
    Cuboid {
        center: Tensor,
        rotation: Tensor,
        half: Tensor,
    },
    Cylinder {
        center: Tensor,
        rotation: Tensor,
        radius: f64,
        half_length: f64,
    },
}

/// Every link's world frame for a batch: `rotations[l]` is (B, 3, 3), `translations[l]` (B, 3).
#[derive(Clone, Debug)]
pub struct LinkFrames {
    /// Link rotation matrices, (B, 3, 3) each.
    pub rotations: Vec<Tensor>,
    /// Link origins, (B, 3) each.
    pub translations: Vec<Tensor>,
}

/// Keeps the norm differentiable at zero (points on a capsule axis, a box face): the value is
/// off by at most `NORM_EPS.sqrt()`.
const NORM_EPS: f64 = 1e-16;

impl TensorHand {
    /// Uploads the model's constants. Fails with [`HandError::Unsupported`] for mesh (convex
    /// hull) collision geometry, which has no analytic distance.
    pub fn new(model: &HandModel, device: &Device, dtype: DType) -> Result<Self, HandError> {
        let mat = |m: &Matrix3<f64>| {
            Tensor::from_iter(m.transpose().iter().copied(), device)?.reshape((3, 3))?.to_dtype(dtype)
        };
        let row =
            |v: &Vector3<f64>| Tensor::from_iter(v.iter().copied(), device)?.reshape((1, 3))?.to_dtype(dtype);
        let mut links = Vec::with_capacity(model.links.len());
        for l in &model.links {
            let motion = match l.joint {
                None => None,
                Some(j) => {
                    let joint = &model.joints[j];
                    let axis = joint.axis.into_inner();
                    Some((
                        j,
                        match joint.kind {
                            JointKind::Revolute | JointKind::Continuous => {
                                let k = axis.cross_matrix();
                                TensorMotion::Rotate {
                                    identity: mat(&Matrix3::identity())?,
                                    k: mat(&k)?,
                                    k2: mat(&(k * k))?,
                                }
                            }
                            JointKind::Prismatic => TensorMotion::Translate { axis: row(&axis)? },
                        },
                    ))
                }
            };
            links.push(TensorLink {
                parent: l.parent,
                rotation: mat(l.origin.rotation.to_rotation_matrix().matrix())?,
                translation: row(&l.origin.translation.vector)?.reshape((3, 1))?,
                motion,
            });
        }
        let mut shapes = Vec::new();
        for (link, l) in model.links.iter().enumerate() {
            for p in &l.collision {
                let frame = |pose: &Isometry3<f64>| -> candle_core::Result<(Tensor, Tensor)> {
                    Ok((row(&pose.translation.vector)?, mat(pose.rotation.to_rotation_matrix().matrix())?))
                };
                let kind = match p {
                    Primitive::Sphere { center, radius } => {
                        ShapeKind::Sphere { center: row(&center.coords)?, radius: *radius }
                    }
                    Primitive::Capsule { a, b, radius } => {
                        let axis = b - a;
                        ShapeKind::Capsule {
                            a: row(&a.coords)?,
                            axis: row(&axis)?,
                            inv_len2: 1.0 / axis.norm_squared().max(f64::MIN_POSITIVE),
                            radius: *radius,
                        }
                    }
                    Primitive::Cuboid { pose, half_extents } => {
                        let (center, rotation) = frame(pose)?;
                        ShapeKind::Cuboid { center, rotation, half: row(half_extents)? }
                    }
                    Primitive::Cylinder { pose, radius, half_length } => {
                        let (center, rotation) = frame(pose)?;
                        ShapeKind::Cylinder { center, rotation, radius: *radius, half_length: *half_length }
                    }
                    Primitive::ConvexHull { .. } => {
                        return Err(HandError::Unsupported(format!(
                            "link {:?} has mesh collision geometry; the differentiable SDF needs capsules, boxes, spheres or cylinders",
                            l.name
                        )));
                    }
                };
                shapes.push(TensorShape { link, kind });
            }
        }
        Ok(Self { links, shapes, dof: model.dof(), device: device.clone(), dtype })
    }

    /// The device the constants live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The dtype of the constants and of the inputs they expect.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// Link frames for B hands: `root_rotation` (B, 3, 3), `root_translation` (B, 3),
    /// `joints` (B, dof), all independent joint values.
    pub fn forward(
        &self,
        root_rotation: &Tensor,
        root_translation: &Tensor,
        joints: &Tensor,
    ) -> Result<LinkFrames, HandError> {
        let b = root_rotation.dim(0)?;
        expect_dims("root_rotation", root_rotation, &[b, 3, 3])?;
        expect_dims("root_translation", root_translation, &[b, 3])?;
        expect_dims("joints", joints, &[b, self.dof])?;
        let mut rotations: Vec<Tensor> = Vec::with_capacity(self.links.len());
        let mut translations: Vec<Tensor> = Vec::with_capacity(self.links.len());
        for link in &self.links {
            let (pr, pt) = match link.parent {
                Some(p) => (&rotations[p], &translations[p]),
                None => (root_rotation, root_translation),
            };
            let mut rotation = pr.broadcast_matmul(&link.rotation)?;
            let mut translation = (pt + pr.broadcast_matmul(&link.translation)?.squeeze(2)?)?;
            match &link.motion {
                None => {}
                Some((j, TensorMotion::Rotate { identity, k, k2 })) => {
                    let q = joints.narrow(1, *j, 1)?.reshape((b, 1, 1))?;
                    let local = identity
                        .broadcast_add(&q.sin()?.broadcast_mul(k)?)?
                        .broadcast_add(&(1.0 - q.cos()?)?.broadcast_mul(k2)?)?;
                    rotation = rotation.matmul(&local)?;
                }
                Some((j, TensorMotion::Translate { axis })) => {
                    let q = joints.narrow(1, *j, 1)?;
                    // The shift is along the axis in this link's frame.
                    let local = q.broadcast_mul(axis)?.unsqueeze(2)?;
                    translation = (translation + rotation.matmul(&local)?.squeeze(2)?)?;
                }
            }
            rotations.push(rotation);
            translations.push(translation);
        }
        Ok(LinkFrames { rotations, translations })
    }

    /// World positions (B, N, 3) of link-frame points.
    pub fn points_in_world(&self, frames: &LinkFrames, points: &[LinkPoint]) -> Result<Tensor, HandError> {
        let mut out = Vec::with_capacity(points.len());
        for p in points {
            let local = Tensor::from_iter(p.pos.coords.iter().copied(), &self.device)?
                .to_dtype(self.dtype)?
                .reshape((1, 1, 3))?;
            let world = local.broadcast_matmul(&frames.rotations[p.link].transpose(1, 2)?)?.squeeze(1)?;
            out.push((world + &frames.translations[p.link])?);
        }
        Ok(Tensor::stack(&out, 1)?)
    }

    /// Signed distance (B, P) of points (B, P, 3) to each hand; negative inside.
    pub fn sdf(&self, frames: &LinkFrames, points: &Tensor) -> Result<Tensor, HandError> {
        let (b, p, three) = points.dims3()?;
        if three != 3 || frames.rotations.first().is_some_and(|r| r.dim(0).ok() != Some(b)) {
            return Err(HandError::Shape {
                what: "points (B, P, 3) against the frames' batch",
                expected: 3,
                got: three,
            });
        }
        if self.shapes.is_empty() {
            return Err(HandError::Unsupported("the hand has no collision geometry".into()));
        }
        let mut distances = Vec::with_capacity(self.shapes.len());
        for shape in &self.shapes {
            let rel = points.broadcast_sub(&frames.translations[shape.link].unsqueeze(1)?)?;
            let local = rel.matmul(&frames.rotations[shape.link])?;
            distances.push(shape.kind.distance(&local)?);
        }
        let all = Tensor::stack(&distances, 2)?;
        debug_assert_eq!(all.dims(), &[b, p, self.shapes.len()]);
        Ok(all.min(2)?)
    }
}

impl ShapeKind {
    /// Signed distance (B, P) for points (B, P, 3) in the link frame.
    fn distance(&self, local: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            ShapeKind::Sphere { center, radius } => norm(&local.broadcast_sub(center)?)? - *radius,
            ShapeKind::Capsule { a, axis, inv_len2, radius } => {
                let v = local.broadcast_sub(a)?;
                let t = (v.broadcast_mul(axis)?.sum_keepdim(D::Minus1)? * *inv_len2)?.clamp(0.0, 1.0)?;
                norm(&(v - t.broadcast_mul(axis)?)?)? - *radius
            }
            ShapeKind::Cuboid { center, rotation, half } => {
                let q =
                    local.broadcast_sub(center)?.broadcast_matmul(rotation)?.abs()?.broadcast_sub(half)?;
                rounded_max(&q)
            }
            ShapeKind::Cylinder { center, rotation, radius, half_length } => {
                let q = local.broadcast_sub(center)?.broadcast_matmul(rotation)?;
                let radial = (norm(&q.narrow(D::Minus1, 0, 2)?)? - *radius)?;
                let axial = (q.narrow(D::Minus1, 2, 1)?.squeeze(D::Minus1)?.abs()? - *half_length)?;
                rounded_max(&Tensor::stack(&[radial, axial], D::Minus1)?)
            }
        }
    }
}

/// |x| over the last axis, differentiable everywhere.
fn norm(x: &Tensor) -> candle_core::Result<Tensor> {
    (x.sqr()?.sum(D::Minus1)? + NORM_EPS)?.sqrt()? - NORM_EPS.sqrt()
}

/// Distance for a box-like shape from its per-axis excesses `q` (…, k): the length of the
/// positive part outside, the largest (negative) excess inside.
fn rounded_max(q: &Tensor) -> candle_core::Result<Tensor> {
    let outside = norm(&q.relu()?)?;
    let inside = q.max(D::Minus1)?.minimum(0.0)?;
    outside + inside
}

fn expect_dims(what: &'static str, t: &Tensor, dims: &[usize]) -> Result<(), HandError> {
    if t.dims() == dims {
        Ok(())
    } else {
        Err(HandError::Shape { what, expected: dims.iter().product(), got: t.elem_count() })
    }
}

/// Packs nalgebra root poses as the (B, 3, 3) rotation and (B, 3) translation tensors that
/// [`TensorHand::forward`] takes.
pub fn root_tensors(
    roots: &[Isometry3<f64>],
    device: &Device,
    dtype: DType,
) -> Result<(Tensor, Tensor), HandError> {
    let b = roots.len();
    let rot: Vec<f64> = roots
        .iter()
        .flat_map(|r| {
            r.rotation.to_rotation_matrix().matrix().transpose().iter().copied().collect::<Vec<_>>()
        })
        .collect();
    let trans: Vec<f64> =
        roots.iter().flat_map(|r| r.translation.vector.iter().copied().collect::<Vec<_>>()).collect();
    Ok((
        Tensor::from_vec(rot, (b, 3, 3), device)?.to_dtype(dtype)?,
        Tensor::from_vec(trans, (b, 3), device)?.to_dtype(dtype)?,
    ))
}

/// Reads link `l`'s poses back from tensors, for checks and for hand-off to CPU code.
pub fn frames_to_isometries(frames: &LinkFrames, link: usize) -> Result<Vec<Isometry3<f64>>, HandError> {
    let r = frames.rotations[link].to_dtype(DType::F64)?.to_vec3::<f64>()?;
    let t = frames.translations[link].to_dtype(DType::F64)?.to_vec2::<f64>()?;
    Ok(r.iter()
        .zip(&t)
        .map(|(r, t)| {
            let m = Matrix3::from_fn(|i, j| r[i][j]);
            let rot = nalgebra::UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(m),
            );
            Isometry3::from_parts(Point3::new(t[0], t[1], t[2]).coords.into(), rot)
        })
        .collect())
}
