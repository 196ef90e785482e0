//! Grasp metrics (UniDexGrasp §C.3.1): how good one grasp is, and how diverse a set of
//! grasps is.
//!
//! Synthesis, the proposal models and evaluation all call these, so they take plain inputs —
//! contact points and normals, point sets, nalgebra rotations and vectors — and only what must
//! see the hand takes the [`crate::hand`] types (link poses from [`crate::hand::Kinematics`],
//! the [`crate::hand::HandSdf`]).
//!
//! | file | concept |
//! |---|---|
//! | `q1.rs` | the ε-metric [`q1`] of [`Contact`]s, its [`Q1Params`] and [`Penetration`] gate |
//! | `hull.rs` | the 6-D convex hull of a wrench set (quickhull), for [`epsilon_quality`] |
//! | `contacts.rs` | [`ContactFinder`]: which links of a hand pose touch the object, and where |
//! | `penetration.rs` | [`object_penetration`] (object into hand), [`table_penetration`] |
//! | `diversity.rs` | [`rotation_std`], [`translation_std`], [`joint_std`], [`keypoint_std`] |
//! | `error.rs` | [`MetricError`] |
//!
//! One grasp's Q1, from a hand pose to the number:
//!
//! ```
//! use nalgebra::{Isometry3, Point3};
//! use unidex_common::hand::{HandModel, HandSdf, Kinematics};
//! use unidex_common::metrics::{
//!     ContactFinder, Penetration, Q1Params, object_penetration, q1, table_penetration,
//! };
//! use unidex_common::objects::{Category, SamplingParams, canonicalize, sample_surface};
//!
//! let model = HandModel::shadow_hand();
//! let ball = canonicalize(&Category::Sphere.generate(0, 0)?)?.scaled(0.05);
//! let cloud = sample_surface(&ball, &SamplingParams { points: 512, oversampling: 2 }, 0)?;
//!
//! // In the object frame (the ball centred at the origin, the table 5 cm below), the open
//! // hand 20 cm above the ball: no contact and no penetration, so Q1 = 0.
//! let mut poses = vec![Isometry3::identity(); model.links.len()];
//! let root = Isometry3::translation(0.0, 0.0, 0.2);
//! Kinematics::<f32>::new(&model).forward(&root, &vec![0.0; model.dof()], &mut poses)?;
//! let params = Q1Params::default();
//! let contacts = ContactFinder::new(&model)?.contacts(&poses, &cloud, &params)?;
//! let penetration = Penetration {
//!     object: f64::from(object_penetration(&HandSdf::new(&model)?, &poses, &cloud.points)?),
//!     table: f64::from(table_penetration(&model, &poses, -0.05)?),
//! };
//! assert!(contacts.is_empty());
//! assert_eq!(penetration, Penetration::default());
//! assert_eq!(q1(&contacts, &Point3::origin(), &penetration, &params)?, 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod contacts;
mod diversity;
mod error;
mod hull;
mod penetration;
mod q1;

pub use contacts::ContactFinder;
pub use diversity::{chordal_l2_mean, joint_std, keypoint_std, rotation_std, translation_std};
pub use error::MetricError;
pub use penetration::{object_penetration, table_penetration};
pub use q1::{Contact, Penetration, Q1Params, contact_wrenches, epsilon_quality, q1};

// Evaluation spreads grasps over rayon's threads.
const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<ContactFinder>();
    send_sync::<MetricError>();
};
