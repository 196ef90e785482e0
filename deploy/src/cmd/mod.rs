//! One module per subcommand family.

pub mod bench;
pub mod hand;
pub mod objects;
