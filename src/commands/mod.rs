//! One module per subcommand.

pub mod cloud;
pub mod disparity;
pub mod eval;
pub mod info;
pub mod input;
pub mod record;
pub mod register;
pub mod run;
pub mod simulate;
