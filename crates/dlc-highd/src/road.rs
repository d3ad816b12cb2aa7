//! The road frame of SPEC §1: `s` along the direction of travel, `l` to the left of travel, at the vehicle's
//! front centre; velocities and accelerations in the same frame.

/// A row in the road frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadFrame {
    /// Longitudinal position of the front centre, increasing in the direction of travel (m).
    pub s: f64,
    /// Lateral position of the front centre, increasing to the left of travel (m).
    pub l: f64,
    /// Longitudinal velocity (m/s).
    pub v_lon: f64,
    /// Lateral velocity, positive toward the left (m/s).
    pub v_lat: f64,
    /// Longitudinal acceleration (m/s²).
    pub a_lon: f64,
    /// Lateral acceleration, positive toward the left (m/s²).
    pub a_lat: f64,
}

/// The image-frame values of one tracks row that the transform needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageRow {
    /// bbox upper-left x.
    pub x: f64,
    /// bbox upper-left y.
    pub y: f64,
    /// bbox extent along x (vehicle length).
    pub width: f64,
    /// bbox extent along y (vehicle width).
    pub height: f64,
    /// xVelocity.
    pub vx: f64,
    /// yVelocity.
    pub vy: f64,
    /// xAcceleration.
    pub ax: f64,
    /// yAcceleration.
    pub ay: f64,
}

/// Maps an image-frame row to the road frame of its driving direction (1: toward −x, 2: toward +x).
pub fn to_road_frame(direction: u8, r: &ImageRow) -> RoadFrame {
    let cy = r.y + r.height / 2.0;
    if direction == 1 {
        RoadFrame { s: -r.x, l: cy, v_lon: -r.vx, v_lat: r.vy, a_lon: -r.ax, a_lat: r.ay }
    } else {
        RoadFrame { s: r.x + r.width, l: -cy, v_lon: r.vx, v_lat: -r.vy, a_lon: r.ax, a_lat: -r.ay }
    }
}

/// Time in seconds of a 1-based frame.
pub fn frame_time(frame: i64, frame_rate: f64) -> f64 {
    (frame - 1) as f64 / frame_rate
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn row(x: f64, y: f64, vx: f64, vy: f64) -> ImageRow {
        ImageRow { x, y, width: 4.5, height: 1.8, vx, vy, ax: 0.5, ay: -0.2 }
    }

    #[test]
    fn front_centre_and_signs_direction_2() {
        // Lower carriageway, driving toward +x, moving up the image (toward its left).
        let r = to_road_frame(2, &row(100.0, 20.0, 30.0, -0.8));
        assert_eq!(r.s, 104.5);
        assert_eq!(r.l, -20.9);
        assert_eq!(r.v_lon, 30.0);
        assert!(r.v_lat > 0.0);
        assert_eq!(r.a_lat, 0.2);
    }

    #[test]
    fn front_centre_and_signs_direction_1() {
        // Upper carriageway, driving toward −x (front at x), moving down the image toward the median = left.
        let r = to_road_frame(1, &row(100.0, 10.0, -30.0, 0.8));
        assert_eq!(r.s, -100.0);
        assert_eq!(r.l, 10.9);
        assert_eq!(r.v_lon, 30.0);
        assert!(r.v_lat > 0.0);
        assert_eq!(r.a_lon, -0.5);
    }

    proptest! {
        #[test]
        fn velocities_are_derivatives_of_positions(x in -500.0..500.0f64, y in 0.0..40.0f64,
                                                  vx in -50.0..50.0f64, vy in -3.0..3.0f64, dir in 1u8..=2) {
            // Advance the image row by dt with its velocity; the road-frame position must advance by the
            // road-frame velocity.
            let dt = 0.04;
            let a = row(x, y, vx, vy);
            let b = ImageRow { x: x + vx * dt, y: y + vy * dt, ..a };
            let (ra, rb) = (to_road_frame(dir, &a), to_road_frame(dir, &b));
            prop_assert!(((rb.s - ra.s) - ra.v_lon * dt).abs() < 1e-9);
            prop_assert!(((rb.l - ra.l) - ra.v_lat * dt).abs() < 1e-9);
        }
    }

    #[test]
    fn time_is_zero_based() {
        assert_eq!(frame_time(1, 25.0), 0.0);
        assert_eq!(frame_time(26, 25.0), 1.0);
    }
}
