//! One module per subcommand.

pub mod bench;
pub mod compare;
pub mod eval;
pub mod map;
pub mod model;
pub mod render;
pub mod run;
