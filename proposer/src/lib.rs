//! # unidex-proposer
//!
//! Grasp dataset synthesis (energy optimisation + simulated validation), the proposal models
//! (GraspIPDF, GraspGlow, ContactNet) and the zenoh queryable that serves grasp goals.
//!
//! Not built yet: synthesis lands with the grasp-synthesis issue. The crate exists now so the
//! workspace has the layout every later change fills in.
