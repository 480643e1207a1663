//! Training of the temporal (Θ) and spatial (Φ) fusion networks: recipes, the training samples
//! of docs/method.md §3 and their augmentation, the parallel loader, and the loops.
//!
//! - [`recipe`]: a training recipe; [`sources`]: where its frames come from; [`samples`] and
//!   [`augment`]: Θ's and Φ's samples; [`loader`]: batches for burn.
//! - [`run`]: a training run and its folder (checkpoints, log, schedule, progress, the learners).
//! - [`bench`](mod@bench): the speed of a step, and its per-layer profile.
//!
//! Layering: [`samples`] and [`augment`] hold no burn types (they work on the geometry crate's
//! images, like the online pipeline); [`loader`] turns samples into burn batches.

pub mod augment;
pub mod bench;
pub mod loader;
pub mod recipe;
pub mod run;
pub mod samples;
pub mod sources;

pub use recipe::{Recipe, RecipeError, Stage};
