//! One module per subcommand family.

pub mod bench;
pub mod env;
pub mod hand;
pub mod metrics;
pub mod objects;
pub mod plot;
pub mod record;
pub mod roles;
pub mod synth;
