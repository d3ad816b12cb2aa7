//! Road geometry of a recording: lane markings in image coordinates and the mapping between simulator lanes
//! (indexed from the right of travel) and highD laneIds.

use crate::config::Layout;

/// Image y of the upper carriageway's top edge line, m.
const TOP_EDGE_Y: f64 = 8.0;

/// Rounds to the 2 decimals the markings are written with, so laneIds derived here match the file.
fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// Marking geometry and lane numbering of one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadGeometry {
    /// Layout this geometry was built for.
    pub layout: Layout,
    /// Lane width, m.
    pub lane_width: f64,
    /// Upper carriageway (direction 1) markings, ascending y, both edge lines included.
    pub upper_markings: Vec<f64>,
    /// Lower carriageway (direction 2) markings, ascending y, both edge lines included.
    pub lower_markings: Vec<f64>,
    all_markings: Vec<f64>,
}

impl RoadGeometry {
    /// Builds the geometry for a layout.
    pub fn new(layout: Layout, lane_width: f64, median_width: f64) -> Self {
        let n_upper = layout.main_lanes() + usize::from(layout.has_ramp());
        let n_lower = layout.main_lanes();
        let upper: Vec<f64> = (0..=n_upper).map(|k| round2(TOP_EDGE_Y + k as f64 * lane_width)).collect();
        let lower_top = TOP_EDGE_Y + n_upper as f64 * lane_width + median_width;
        let lower: Vec<f64> = (0..=n_lower).map(|k| round2(lower_top + k as f64 * lane_width)).collect();
        let mut all: Vec<f64> = upper.iter().chain(lower.iter()).copied().collect();
        all.sort_by(f64::total_cmp);
        RoadGeometry { layout, lane_width, upper_markings: upper, lower_markings: lower, all_markings: all }
    }

    /// Number of lanes of a carriageway (direction 1 or 2), acceleration lane included.
    pub fn lanes(&self, direction: u8) -> usize {
        if direction == 1 { self.upper_markings.len() - 1 } else { self.lower_markings.len() - 1 }
    }

    /// highD laneId of a centre y: 1 + number of markings above it.
    pub fn lane_id_of_y(&self, cy: f64) -> u8 {
        1 + self.all_markings.iter().take_while(|&&m| m < cy).count() as u8
    }

    /// Image y of the centre of a vehicle at lateral position `q`, in lane units from the right of travel
    /// (q = 0 is the centre of the rightmost lane, q = 1 the next lane to the left, ...).
    pub fn centre_y(&self, direction: u8, q: f64) -> f64 {
        if direction == 1 {
            self.upper_markings[0] + (q + 0.5) * self.lane_width
        } else {
            self.lower_markings[self.lower_markings.len() - 1] - (q + 0.5) * self.lane_width
        }
    }

    /// d(y)/d(q): +lane width for direction 1 (left of travel is down the image), −lane width for direction 2.
    pub fn y_per_lane(&self, direction: u8) -> f64 {
        if direction == 1 { self.lane_width } else { -self.lane_width }
    }

    /// highD laneId of simulator lane `lane` (0 = rightmost) of a carriageway.
    pub fn lane_id(&self, direction: u8, lane: usize) -> u8 {
        self.lane_id_of_y(self.centre_y(direction, lane as f64))
    }

    /// laneId range `(min, max)` of a carriageway.
    pub fn lane_id_range(&self, direction: u8) -> (u8, u8) {
        let a = self.lane_id(direction, 0);
        let b = self.lane_id(direction, self.lanes(direction) - 1);
        (a.min(b), a.max(b))
    }

    /// laneId of the acceleration lane, if the layout has one.
    pub fn acceleration_lane_id(&self) -> Option<u8> {
        self.layout.has_ramp().then(|| self.lane_id(1, 0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_ids_follow_highd() {
        let g = RoadGeometry::new(Layout::TwoByThree, 3.75, 4.5);
        assert_eq!(g.lane_id_range(1), (2, 4));
        assert_eq!(g.lane_id_range(2), (6, 8));
        // direction 1: rightmost lane is the smallest id; direction 2: the largest.
        assert_eq!(g.lane_id(1, 0), 2);
        assert_eq!(g.lane_id(2, 0), 8);
        let g = RoadGeometry::new(Layout::TwoByTwo, 3.75, 4.5);
        assert_eq!(g.lane_id_range(1), (2, 3));
        assert_eq!(g.lane_id_range(2), (5, 6));
        let g = RoadGeometry::new(Layout::TwoByThreeMerge, 3.75, 4.5);
        assert_eq!(g.upper_markings.len(), 5);
        assert_eq!(g.lane_id_range(1), (2, 5));
        assert_eq!(g.lane_id_range(2), (7, 9));
        assert_eq!(g.acceleration_lane_id(), Some(2));
        assert!(g.lower_markings[0] > g.upper_markings[4]);
    }
}
