//! Training of the temporal (Θ) and spatial (Φ) fusion networks: recipes, loops, checkpoints.
//!
//! This crate holds the training recipes of SPEC §3 as typed, validated configurations; the
//! training loops build on them.

pub mod recipe;

pub use recipe::{Recipe, RecipeError, Stage};
