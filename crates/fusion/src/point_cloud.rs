//! The global point cloud P: world positions, colours ς and confidences ρ, structure of arrays.
//!
//! Points are only appended and compacted in place, so a frame's update allocates nothing per
//! point once the vectors have grown to the scene's size.

use tcod_geometry::splat::SplatPoints;

/// The scene so far: one position, colour and confidence ρ per point (docs/method.md §1).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GlobalPointCloud {
    positions: Vec<[f32; 3]>,
    colours: Vec<[f32; 3]>,
    confidences: Vec<f32>,
}

impl GlobalPointCloud {
    /// An empty cloud.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// World coordinates (metres, OpenCV world of the poses).
    pub fn positions(&self) -> &[[f32; 3]] {
        &self.positions
    }

    /// RGB in [0, 1].
    pub fn colours(&self) -> &[[f32; 3]] {
        &self.colours
    }

    /// ρ per point, in [0, max_w].
    pub fn confidences(&self) -> &[f32] {
        &self.confidences
    }

    /// The three arrays at once, mutably (the update writes them in parallel).
    pub fn arrays_mut(&mut self) -> (&mut [[f32; 3]], &mut [[f32; 3]], &mut [f32]) {
        (
            &mut self.positions,
            &mut self.colours,
            &mut self.confidences,
        )
    }

    /// The points as the splat renderer takes them.
    pub fn as_splat_points(&self) -> SplatPoints<'_> {
        SplatPoints {
            positions: &self.positions,
            colours: &self.colours,
            confidences: &self.confidences,
        }
    }

    /// Room for `additional` more points.
    pub fn reserve(&mut self, additional: usize) {
        self.positions.reserve(additional);
        self.colours.reserve(additional);
        self.confidences.reserve(additional);
    }

    /// Adds a point: world position (metres), RGB in [0, 1], confidence ρ.
    pub fn push(&mut self, position: [f32; 3], colour: [f32; 3], confidence: f32) {
        self.positions.push(position);
        self.colours.push(colour);
        self.confidences.push(confidence);
    }

    /// Removes every point.
    pub fn clear(&mut self) {
        self.positions.clear();
        self.colours.clear();
        self.confidences.clear();
    }

    /// Keeps the points whose confidence satisfies `keep`, in their order, compacting in place.
    /// Returns how many were removed.
    pub fn retain_by_confidence(&mut self, mut keep: impl FnMut(f32) -> bool) -> usize {
        let before = self.len();
        let mut write = 0;
        for read in 0..before {
            if keep(self.confidences[read]) {
                if write != read {
                    self.positions[write] = self.positions[read];
                    self.colours[write] = self.colours[read];
                    self.confidences[write] = self.confidences[read];
                }
                write += 1;
            }
        }
        self.positions.truncate(write);
        self.colours.truncate(write);
        self.confidences.truncate(write);
        before - write
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retain_compacts_all_three_arrays_in_order() {
        let mut cloud = GlobalPointCloud::new();
        for i in 0..6 {
            let v = i as f32;
            cloud.push([v, 0.0, 1.0], [v / 10.0; 3], v);
        }
        let removed = cloud.retain_by_confidence(|rho| rho != 1.0 && rho != 4.0);
        assert_eq!(removed, 2);
        assert_eq!(cloud.len(), 4);
        assert_eq!(cloud.confidences(), &[0.0, 2.0, 3.0, 5.0]);
        assert_eq!(cloud.positions()[1], [2.0, 0.0, 1.0]);
        assert_eq!(cloud.colours()[3], [0.5; 3]);
        let points = cloud.as_splat_points();
        assert_eq!(points.positions.len(), 4);
    }
}
