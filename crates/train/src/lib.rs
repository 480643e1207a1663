//! Training of the temporal (Θ) and spatial (Φ) fusion networks: recipes, the training samples
//! of docs/method.md §3 and their augmentation, the parallel loader, and the loops.
//!
//! Layering: [`samples`] and [`augment`] hold no burn types (they work on the geometry crate's
//! images, like the online pipeline); [`loader`] turns samples into burn batches.

pub mod augment;
pub mod bench;
pub mod checkpoint;
pub mod loader;
pub mod progress;
pub mod recipe;
pub mod run;
pub mod run_log;
pub mod samples;
pub mod schedule;
pub mod step_profile;
pub mod steps;

pub use recipe::{Recipe, RecipeError, Stage};
