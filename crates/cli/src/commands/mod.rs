//! One module per subcommand.

pub mod args;
pub mod bench;
pub mod check;
pub mod convert;
pub mod demo;
pub mod eval;
pub mod export;
pub mod infer;
pub mod model;
pub mod output;
pub mod samples;
pub mod stereo;
pub mod synth;
pub mod train;
