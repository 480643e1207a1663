//! The colour maps of every picture. Depth uses jet (blue = near, red = far; its hue changes
//! fast everywhere, so the small depth changes between frames that flicker is made of stay
//! visible); weights in [0, 1] use viridis (dark purple = 0, yellow = 1), so the two kinds of
//! panel cannot be mistaken.

use plotters::prelude::{ColorMap as _, ViridisRGB};

/// The jet colour of `t` in [0, 1] (clamped), as 8-bit RGB: blue → cyan → yellow → red,
/// piecewise linear in each channel.
pub fn jet(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let channel =
        |centre: f32| ((1.5 - (4.0 * t - centre).abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    [channel(3.0), channel(2.0), channel(1.0)]
}

/// Which colour map a scale uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColourMap {
    /// Blue → cyan → yellow → red (depth).
    Jet,
    /// Dark purple → teal → yellow (weights).
    Viridis,
}

impl ColourMap {
    /// The colour at `t` in [0, 1] (clamped).
    pub fn colour(self, t: f32) -> [u8; 3] {
        let t = if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.0
        };
        match self {
            ColourMap::Jet => jet(t),
            ColourMap::Viridis => {
                let c = ViridisRGB.get_color(t);
                [c.0, c.1, c.2]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_runs_from_blue_to_red() {
        assert_eq!(jet(0.0), [0, 0, 128]);
        assert_eq!(jet(0.5), [128, 255, 128]);
        assert_eq!(jet(1.0), [128, 0, 0]);
        assert_eq!(jet(-3.0), jet(0.0));
        assert_eq!(ColourMap::Jet.colour(f32::NAN), jet(0.0));
    }
}
