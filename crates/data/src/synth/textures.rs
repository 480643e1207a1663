//! Procedural textures on a surface's local 2-D texture coordinates (metres along the surface,
//! see [`crate::synth::shapes`]), so a texture moves with its object.
//!
//! Every pattern has soft transitions (a clamped sine instead of a hard step) so its spectrum is
//! limited before the renderer's supersampling: hard edges would alias and break the
//! photometric consistency the flow tests rely on.

use super::rng::{derive_seed, fractal_noise, SynthRng};

/// Linear RGB albedo in `[0, 1]`.
pub type Rgb = [f64; 3];

/// How sharp pattern edges are: a sine scaled by this and clamped to ±1. An edge then takes
/// about `1/(π·EDGE_SHARPNESS)` of a period to cross, i.e. ~8 % of a checker cell.
const EDGE_SHARPNESS: f64 = 4.0;

/// The two-colour pattern of a [`Texture`], sizes in metres along the surface.
#[derive(Clone, Debug, PartialEq)]
pub enum Pattern {
    /// Squares of side `cell` metres.
    Checker {
        /// Side of a square, metres.
        cell: f64,
    },
    /// Parallel bands of `period` metres at `angle` radians from the u axis.
    Stripes {
        /// Width of a pair of bands, metres.
        period: f64,
        /// Direction across the bands, radians from the u axis.
        angle: f64,
    },
    /// Fractal value noise with features about `scale` metres wide.
    Noise {
        /// Feature size, metres.
        scale: f64,
        /// Number of noise octaves summed.
        octaves: u32,
        /// Seed of the noise.
        seed: u64,
    },
    /// A ramp from colour a to b and back (a triangle wave), `period` metres along `angle`.
    Gradient {
        /// Length of one a→b→a cycle, metres.
        period: f64,
        /// Direction of the ramp, radians from the u axis.
        angle: f64,
    },
}

/// A two-colour pattern with a faint noise overlay that keeps flat regions textured.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// The pattern mixing the two colours.
    pub pattern: Pattern,
    /// The first colour.
    pub colour_a: Rgb,
    /// The second colour.
    pub colour_b: Rgb,
    /// Offset added to the texture coordinates, so patterns do not all start at the origin.
    pub offset: [f64; 2],
    /// Amplitude of the multiplicative detail noise (0 = none).
    pub detail: f64,
    detail_seed: u64,
}

#[inline]
fn soft_square(phase: f64) -> f64 {
    (phase.sin() * EDGE_SHARPNESS).clamp(-1.0, 1.0)
}

impl Texture {
    /// A texture of `pattern` between the two colours, shifted by `offset` (metres), with
    /// detail noise of amplitude `detail` drawn from `detail_seed`.
    pub fn new(
        pattern: Pattern,
        colour_a: Rgb,
        colour_b: Rgb,
        offset: [f64; 2],
        detail: f64,
        detail_seed: u64,
    ) -> Self {
        Self {
            pattern,
            colour_a,
            colour_b,
            offset,
            detail,
            detail_seed,
        }
    }

    /// A random texture: pattern kind, sizes and colours drawn from `rng`. `size` is the typical
    /// extent of the surface in metres, so patterns repeat a few times across it.
    pub fn random(rng: &mut SynthRng, size: f64) -> Self {
        let pattern = match rng.int(0, 3) {
            0 => Pattern::Checker {
                cell: size * rng.uniform(0.12, 0.3),
            },
            1 => Pattern::Stripes {
                period: size * rng.uniform(0.15, 0.4),
                angle: rng.uniform(0.0, std::f64::consts::PI),
            },
            2 => Pattern::Noise {
                scale: size * rng.uniform(0.1, 0.3),
                octaves: 3,
                seed: rng.next_u64(),
            },
            _ => Pattern::Gradient {
                period: size * rng.uniform(0.5, 1.5),
                angle: rng.uniform(0.0, std::f64::consts::PI),
            },
        };
        let colour_a = random_colour(rng);
        let mut colour_b = random_colour(rng);
        // Keep enough contrast for the pattern to be visible (and for matching to work).
        if luminance(&colour_a) - luminance(&colour_b) < 0.15
            && luminance(&colour_b) - luminance(&colour_a) < 0.15
        {
            colour_b = colour_b.map(|c| {
                if luminance(&colour_a) > 0.5 {
                    c * 0.35
                } else {
                    0.35 + 0.65 * c
                }
            });
        }
        let offset = [rng.uniform(0.0, 10.0), rng.uniform(0.0, 10.0)];
        Self::new(pattern, colour_a, colour_b, offset, 0.15, rng.next_u64())
    }

    /// The albedo at texture coordinates `(u, v)`.
    pub fn albedo(&self, u: f64, v: f64) -> Rgb {
        let (u, v) = (u + self.offset[0], v + self.offset[1]);
        let pi = std::f64::consts::PI;
        let mix = match &self.pattern {
            Pattern::Checker { cell } => {
                0.5 + 0.5 * soft_square(pi * u / cell) * soft_square(pi * v / cell)
            }
            Pattern::Stripes { period, angle } => {
                let t = u * angle.cos() + v * angle.sin();
                0.5 + 0.5 * soft_square(2.0 * pi * t / period)
            }
            Pattern::Noise {
                scale,
                octaves,
                seed,
            } => (0.5 + 0.8 * fractal_noise(*seed, u / scale, v / scale, *octaves)).clamp(0.0, 1.0),
            Pattern::Gradient { period, angle } => {
                let t = (u * angle.cos() + v * angle.sin()) / period;
                1.0 - 2.0 * (t - (t + 0.5).floor()).abs()
            }
        };
        let detail = if self.detail > 0.0 {
            let scale = self.feature_size() * 0.25;
            1.0 + self.detail
                * fractal_noise(derive_seed(self.detail_seed, &[1]), u / scale, v / scale, 2)
        } else {
            1.0
        };
        std::array::from_fn(|c| {
            ((self.colour_a[c] * (1.0 - mix) + self.colour_b[c] * mix) * detail).clamp(0.0, 1.0)
        })
    }

    /// The pattern's characteristic length in metres.
    pub fn feature_size(&self) -> f64 {
        match &self.pattern {
            Pattern::Checker { cell } => *cell,
            Pattern::Stripes { period, .. } => period * 0.5,
            Pattern::Noise { scale, .. } => *scale,
            Pattern::Gradient { period, .. } => *period,
        }
    }
}

fn luminance(c: &Rgb) -> f64 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

/// A saturated-ish random colour: a random hue at random value, away from pure black/white.
fn random_colour(rng: &mut SynthRng) -> Rgb {
    let hue = rng.uniform(0.0, 6.0);
    let saturation = rng.uniform(0.2, 0.9);
    let value = rng.uniform(0.25, 0.95);
    let chroma = value * saturation;
    let x = chroma * (1.0 - ((hue % 2.0) - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (chroma, x, 0.0),
        1 => (x, chroma, 0.0),
        2 => (0.0, chroma, x),
        3 => (0.0, x, chroma),
        4 => (x, 0.0, chroma),
        _ => (chroma, 0.0, x),
    };
    let m = value - chroma;
    [r + m, g + m, b + m]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_alternates_between_cells() {
        let texture = Texture::new(
            Pattern::Checker { cell: 1.0 },
            [0.0; 3],
            [1.0; 3],
            [0.0, 0.0],
            0.0,
            0,
        );
        // Cell centres: (0.5, 0.5) is "b" (both sines positive), (1.5, 0.5) is "a".
        assert!((texture.albedo(0.5, 0.5)[0] - 1.0).abs() < 1e-12);
        assert!(texture.albedo(1.5, 0.5)[0].abs() < 1e-12);
        assert!(texture.albedo(1.5, 1.5)[0] > 0.999);
        // At an edge the pattern is halfway, not a step.
        assert!((texture.albedo(1.0, 0.5)[0] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn random_textures_stay_in_range_and_have_contrast() {
        let mut rng = SynthRng::new(11);
        for _ in 0..50 {
            let texture = Texture::random(&mut rng, 2.0);
            let samples: Vec<f64> = (0..400)
                .map(|k| luminance(&texture.albedo((k % 20) as f64 * 0.1, (k / 20) as f64 * 0.1)))
                .collect();
            assert!(samples.iter().all(|s| (0.0..=1.0).contains(s)));
            let spread = samples.iter().cloned().fold(f64::MIN, f64::max)
                - samples.iter().cloned().fold(f64::MAX, f64::min);
            assert!(spread > 0.05, "{texture:?} has spread {spread}");
        }
    }
}
