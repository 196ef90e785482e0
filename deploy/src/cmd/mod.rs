//! One module per subcommand family.

pub mod bench;
pub mod env;
pub mod hand;
pub mod objects;
