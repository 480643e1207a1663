//! Synthetic scenes with exact ground truth (`tcod synth`).
//!
//! A random room with moving textured objects is ray cast analytically ([`render`]): RGB
//! (anti-aliased, Lambertian + ambient), ground-truth z-depth, exact forward optical flow with
//! occlusion flags and the dynamic-object mask. [`estimator`] turns the ground truth into the
//! kind of depth a real stereo or monocular estimator produces, and [`generate`] writes whole
//! native sequences (docs/method.md §4), in parallel and deterministically for a seed. [`layouts`]
//! rewrites such a sequence as other tools lay data out (a COLMAP dense workspace, TUM RGB-D).

pub mod estimator;
pub mod generate;
pub mod layouts;
pub mod render;
pub mod rng;
pub mod scene;
pub mod shapes;
pub mod textures;
pub mod trajectory;
