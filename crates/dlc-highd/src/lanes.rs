//! Lane layouts from the lane markings: laneId ranges per carriageway, left/right, lane index from the right,
//! and acceleration lanes (SPEC §1–2, highd-format.md "laneId numbering").

use serde::Serialize;

/// The lanes of one recording, derived from its markings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LaneLayout {
    /// Number of lanes of the upper carriageway (driving direction 1).
    pub upper_lanes: u32,
    /// Number of lanes of the lower carriageway (driving direction 2).
    pub lower_lanes: u32,
    /// laneIds that are acceleration lanes (merge lanes).
    pub acceleration_lanes: Vec<i32>,
}

impl LaneLayout {
    /// Builds the layout from the marking counts; an acceleration lane is the rightmost lane of a carriageway
    /// with one more lane than the other (SPEC §2).
    pub fn from_markings(upper: &[f64], lower: &[f64]) -> LaneLayout {
        let upper_lanes = upper.len().saturating_sub(1) as u32;
        let lower_lanes = lower.len().saturating_sub(1) as u32;
        let mut layout = LaneLayout { upper_lanes, lower_lanes, acceleration_lanes: Vec::new() };
        if upper_lanes == lower_lanes + 1 {
            layout.acceleration_lanes.push(layout.rightmost(1));
        } else if lower_lanes == upper_lanes + 1 {
            layout.acceleration_lanes.push(layout.rightmost(2));
        }
        layout
    }

    /// Overrides the acceleration lanes (config `labelling.merge_lanes`).
    pub fn with_acceleration_lanes(mut self, lanes: Vec<i32>) -> LaneLayout {
        self.acceleration_lanes = lanes;
        self
    }

    /// Inclusive laneId range of a driving direction (1 upper, 2 lower).
    pub fn lane_range(&self, direction: u8) -> (i32, i32) {
        let nu = self.upper_lanes as i32;
        let nl = self.lower_lanes as i32;
        if direction == 1 { (2, 1 + nu) } else { (nu + 3, nu + 2 + nl) }
    }

    /// laneId of the rightmost lane of a direction.
    pub fn rightmost(&self, direction: u8) -> i32 {
        let (lo, hi) = self.lane_range(direction);
        if direction == 1 { lo } else { hi }
    }

    /// True if `lane` lies inside the direction's range.
    pub fn contains(&self, direction: u8, lane: i32) -> bool {
        let (lo, hi) = self.lane_range(direction);
        (lo..=hi).contains(&lane)
    }

    /// Lane index from the right (1 = rightmost), if `lane` is inside the direction's range.
    pub fn lane_from_right(&self, direction: u8, lane: i32) -> Option<i32> {
        let (lo, hi) = self.lane_range(direction);
        if !(lo..=hi).contains(&lane) {
            return None;
        }
        Some(if direction == 1 { lane - lo + 1 } else { hi - lane + 1 })
    }

    /// laneId of the lane to the left (in the direction of travel) of `lane`.
    pub fn left_of(direction: u8, lane: i32) -> i32 {
        if direction == 1 { lane + 1 } else { lane - 1 }
    }

    /// True when going from `from` to `to` is a move to the left in the direction of travel.
    pub fn is_left_change(direction: u8, from: i32, to: i32) -> bool {
        if direction == 1 { to > from } else { to < from }
    }

    /// True if `lane` is an acceleration lane.
    pub fn is_acceleration_lane(&self, lane: i32) -> bool {
        self.acceleration_lanes.contains(&lane)
    }

    /// laneIds of a direction, right to left.
    pub fn lanes_right_to_left(&self, direction: u8) -> Vec<i32> {
        let (lo, hi) = self.lane_range(direction);
        if direction == 1 { (lo..=hi).collect() } else { (lo..=hi).rev().collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_match_the_highd_tables() {
        let m3 = [0.0, 1.0, 2.0, 3.0];
        let m2 = [0.0, 1.0, 2.0];
        let l = LaneLayout::from_markings(&m3, &m3);
        assert_eq!((l.lane_range(1), l.lane_range(2)), ((2, 4), (6, 8)));
        assert!(l.acceleration_lanes.is_empty());
        let l = LaneLayout::from_markings(&m2, &m2);
        assert_eq!((l.lane_range(1), l.lane_range(2)), ((2, 3), (5, 6)));
        // Recordings 58-60: 5 upper markings, 4 lower.
        let l = LaneLayout::from_markings(&[0.0, 1.0, 2.0, 3.0, 4.0], &m3);
        assert_eq!((l.lane_range(1), l.lane_range(2)), ((2, 5), (7, 9)));
        assert_eq!(l.acceleration_lanes, vec![2]);
        assert_eq!(l.lane_from_right(1, 2), Some(1));
        assert_eq!(l.lane_from_right(2, 9), Some(1));
        assert_eq!(l.lane_from_right(2, 7), Some(3));
        assert_eq!(l.lane_from_right(2, 6), None);
    }

    #[test]
    fn left_is_increasing_in_direction_1_and_decreasing_in_2() {
        assert!(LaneLayout::is_left_change(1, 3, 4));
        assert!(!LaneLayout::is_left_change(1, 4, 3));
        assert!(LaneLayout::is_left_change(2, 7, 6));
        assert_eq!(LaneLayout::left_of(1, 3), 4);
        assert_eq!(LaneLayout::left_of(2, 7), 6);
    }
}
