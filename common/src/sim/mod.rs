//! The physics of one tabletop world on rapier: table, object, ShadowHand.
//!
//! | file | concept |
//! |---|---|
//! | `params.rs` | [`SimParams`], [`JointModel`], [`RootDrive`]: every number, with units and defaults |
//! | `scene.rs` | the table top at z = 0 and the object from its convex pieces |
//! | `hull.rs` | the collider of a convex piece, whose large faces keep their extent in contacts |
//! | `hand.rs` | the hand in rapier: bodies, colliders, motorised joints, the root anchor |
//! | `contacts.rs` | collision groups: which hand parts touch each other |
//! | `forces.rs` | contact forces from rapier's impulses (and the impulse → force scale) |
//! | `drive.rs` | commands → targets, with non-finite/out-of-range inputs counted ([`RejectedInputs`]) |
//! | `state.rs` | [`SimState`], the plain-data readout |
//! | `tabletop.rs` | [`Tabletop`]: one world and its control step |
//! | `top_down.rs` | [`TopDownGrasp`], the default goal: a grasp from above that proves the physics can hold |
//! | `drop.rs` | [`drop_and_settle`]: an object let go above the table comes to rest |
//! | `error.rs` | [`SimError`] |
//!
//! Why it is built this way (impulse joints, force-based motors, a motorised root anchor,
//! Coulomb friction) is measured in `BENCHMARKS.md`, "Environment physics (issue 3)".

mod contacts;
mod drive;
mod drop;
mod error;
mod forces;
mod hand;
mod hull;
mod params;
mod scene;
mod state;
mod tabletop;
mod top_down;

pub use drive::RejectedInputs;
pub use drop::{drop_and_settle, uniform_rotation};
pub use error::SimError;
pub use hand::JointViolation;
pub use params::{JointModel, RootDrive, SimParams};
pub use state::SimState;
pub use tabletop::Tabletop;
pub use top_down::TopDownGrasp;

/// The version of this physics: bumped whenever the same [`SimParams`], placement and commands
/// stop giving the same trajectory (a rapier update, a change in how the hand or the object is
/// built or driven). A recording stores it, and re-simulation refuses another version by name.
pub const PHYSICS_VERSION: u32 = 1;

// A world is stepped on whichever rayon thread picks it up.
const _: () = {
    const fn send<T: Send>() {}
    send::<Tabletop>();
    send::<SimState>();
};
