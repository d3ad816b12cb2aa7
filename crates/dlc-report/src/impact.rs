//! The paper's lane-change impact analysis (SPEC §10, tables `speed_change_rate` and `ttc_change`): how the
//! follower in the target lane is affected by the test-split lane changes, for the cases the model also
//! predicts as a change (TN in the paper's naming) against those it predicts as keep (FP).
//!
//! Conventions:
//! - speed change rate = `(v_end − v_start) / v_start`; only cases with a follower, finite speeds and
//!   `v_start > 0` are rated, and they are the denominator of the rate shares;
//! - TTC is positive when closing, negative when opening and 0 when there is no leader. The paper's rules are
//!   applied as written; the case it leaves open, `TTC_end = 0` (no leader at `t_end`), is treated like
//!   `TTC_end < 0` (no collision course), so `start > 0, end = 0` is positive and `start ≤ 0, end = 0` is none;
//! - cases with a non-finite TTC are not classified and not counted in the safety denominator;
//! - a share with an empty denominator is NaN.
//!
//! The follower itself is found by pure geometry on one frame ([`observe_follower`] over [`VehicleAt`]
//! scenes); reading the scenes from the tracks is the caller's (`collect`).

use serde::{Deserialize, Serialize};

/// Which cell of the paper's confusion matrix a lane-change case falls in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ImpactGroup {
    /// Predicted change and actual change (the paper's "true negative").
    Tn,
    /// Predicted keep but actual change (the paper's "false positive").
    Fp,
}

/// The follower in the target lane, observed at the ego's `t_start` and `t_end`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FollowerObs {
    /// Follower speed at `t_start`, m/s.
    pub v_start: f64,
    /// Follower speed at `t_end`, m/s.
    pub v_end: f64,
    /// Follower TTC to its leader at `t_start`, s (positive = closing, negative = opening, 0 = no leader).
    pub ttc_start: f64,
    /// Follower TTC to its leader (the ego) at `t_end`, s.
    pub ttc_end: f64,
}

/// One test-split lane-change case.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImpactCase {
    /// Case identifier (for tracing back).
    pub case_id: i64,
    /// TN or FP.
    pub group: ImpactGroup,
    /// The follower in the target lane, if there is one.
    pub follower: Option<FollowerObs>,
}

/// The safety impact of a lane change on the follower in the target lane.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafetyImpact {
    /// The follower's situation got safer.
    Positive,
    /// The follower's situation got less safe.
    Negative,
    /// No impact.
    NoImpact,
}

/// Thresholds of the speed change rate table: shares of rate < 0, < −1 %, < −2 %, < −3 %.
pub const RATE_THRESHOLDS: [f64; 4] = [0.0, -0.01, -0.02, -0.03];

/// `(v_end − v_start) / v_start`; `None` unless both speeds are finite and `v_start > 0`.
pub fn speed_change_rate(v_start: f64, v_end: f64) -> Option<f64> {
    (v_start.is_finite() && v_end.is_finite() && v_start > 0.0).then(|| (v_end - v_start) / v_start)
}

/// The paper's safety rule; `TTC_end = 0` (no leader) counts as `TTC_end < 0`. `None` for a non-finite TTC.
pub fn safety_impact(ttc_start: f64, ttc_end: f64) -> Option<SafetyImpact> {
    if !ttc_start.is_finite() || !ttc_end.is_finite() {
        return None;
    }
    Some(match (ttc_start > 0.0, ttc_end > 0.0) {
        (true, false) => SafetyImpact::Positive,
        (false, true) => SafetyImpact::Negative,
        (false, false) => SafetyImpact::NoImpact,
        (true, true) => {
            let d = ttc_end - ttc_start;
            if d > 0.0 {
                SafetyImpact::Positive
            } else if d < 0.0 {
                SafetyImpact::Negative
            } else {
                SafetyImpact::NoImpact
            }
        }
    })
}

/// `num / den`, NaN when `den` is 0.
fn share(num: u64, den: u64) -> f64 {
    if den == 0 { f64::NAN } else { num as f64 / den as f64 }
}

/// The impact figures of one group (TN or FP).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GroupImpact {
    /// Lane-change cases in the group.
    pub cases: u64,
    /// Cases with a follower in the target lane.
    pub with_follower: u64,
    /// Cases with a rated speed change (follower, finite speeds, `v_start > 0`): the rate denominator.
    pub rated: u64,
    /// Cases with rate below each of [`RATE_THRESHOLDS`].
    pub rate_below: [u64; 4],
    /// `rate_below / rated`.
    #[serde(with = "dlc_core::nan_null")]
    pub share_rate_below: [f64; 4],
    /// Cases with a classified safety impact (follower, finite TTCs): the safety denominator.
    pub classified: u64,
    /// Cases with positive, negative and no safety impact.
    pub safety_counts: [u64; 3],
    /// Share of positive safety impact.
    #[serde(with = "dlc_core::nan_null")]
    pub share_positive: f64,
    /// Share of negative safety impact.
    #[serde(with = "dlc_core::nan_null")]
    pub share_negative: f64,
    /// Share of no safety impact.
    #[serde(with = "dlc_core::nan_null")]
    pub share_none: f64,
    /// The rated speed change rates in case order (for the histogram).
    pub rates: Vec<f64>,
}

impl GroupImpact {
    fn of<'a>(cases: impl Iterator<Item = &'a ImpactCase>) -> GroupImpact {
        let mut g = GroupImpact::default();
        for case in cases {
            g.cases += 1;
            let Some(f) = case.follower else { continue };
            g.with_follower += 1;
            if let Some(rate) = speed_change_rate(f.v_start, f.v_end) {
                g.rated += 1;
                for (count, threshold) in g.rate_below.iter_mut().zip(RATE_THRESHOLDS) {
                    *count += u64::from(rate < threshold);
                }
                g.rates.push(rate);
            }
            if let Some(impact) = safety_impact(f.ttc_start, f.ttc_end) {
                g.classified += 1;
                g.safety_counts[impact as usize] += 1;
            }
        }
        g.share_rate_below = g.rate_below.map(|c| share(c, g.rated));
        g.share_positive = share(g.safety_counts[SafetyImpact::Positive as usize], g.classified);
        g.share_negative = share(g.safety_counts[SafetyImpact::Negative as usize], g.classified);
        g.share_none = share(g.safety_counts[SafetyImpact::NoImpact as usize], g.classified);
        g
    }
}

/// The paper's two impact tables, one [`GroupImpact`] per group.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ImpactTable {
    /// Predicted change and actual change.
    pub tn: GroupImpact,
    /// Predicted keep but actual change.
    pub fp: GroupImpact,
}

impl ImpactTable {
    /// Both groups' figures from the cases.
    pub fn compute(cases: &[ImpactCase]) -> ImpactTable {
        ImpactTable {
            tn: GroupImpact::of(cases.iter().filter(|c| c.group == ImpactGroup::Tn)),
            fp: GroupImpact::of(cases.iter().filter(|c| c.group == ImpactGroup::Fp)),
        }
    }
}

// ---- Finding the follower and its TTC in a scene (pure geometry on one frame) ----

/// A vehicle at one frame, in the road frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleAt {
    /// Track id.
    pub id: i32,
    /// highD laneId.
    pub lane: i32,
    /// Front position along travel, m.
    pub s: f64,
    /// Longitudinal speed, m/s.
    pub v: f64,
    /// Length, m.
    pub length: f64,
}

/// The nearest vehicle in `lane` whose front is behind `s` (excluding `exclude`); pass the ego's rear as
/// `s` so that vehicles alongside it do not count as its follower.
pub fn follower_in_lane(scene: &[VehicleAt], lane: i32, s: f64, exclude: i32) -> Option<VehicleAt> {
    scene
        .iter()
        .filter(|v| v.lane == lane && v.id != exclude && v.s < s)
        .max_by(|a, b| a.s.total_cmp(&b.s))
        .copied()
}

/// The nearest vehicle in `lane` whose front is ahead of `s` (excluding `exclude`).
pub fn leader_in_lane(scene: &[VehicleAt], lane: i32, s: f64, exclude: i32) -> Option<VehicleAt> {
    scene
        .iter()
        .filter(|v| v.lane == lane && v.id != exclude && v.s > s)
        .min_by(|a, b| a.s.total_cmp(&b.s))
        .copied()
}

/// TTC of `follower` to `leader` (SPEC §10): bumper gap over closing speed; positive = closing, negative =
/// opening, 0 = no leader; equal speeds give the most negative finite value (never colliding).
pub fn ttc(follower: &VehicleAt, leader: Option<&VehicleAt>) -> f64 {
    let Some(l) = leader else { return 0.0 };
    let gap = l.s - l.length - follower.s;
    let closing = follower.v - l.v;
    if closing == 0.0 { f64::MIN } else { gap / closing }
}

/// The follower observation of one lane change: the follower in `to_lane` wholly behind the ego at `start`
/// (front behind the ego's rear; a vehicle alongside is not a follower), its speed and TTC to its leader at
/// `start`, and at `end` its speed and TTC to the ego. None when there is no follower at `start`, or at `end`
/// it has left the window, left `to_lane` or is no longer behind the ego.
pub fn observe_follower(
    at_start: &[VehicleAt],
    at_end: &[VehicleAt],
    ego: i32,
    to_lane: i32,
) -> Option<FollowerObs> {
    let ego_start = at_start.iter().find(|v| v.id == ego)?;
    let f = follower_in_lane(at_start, to_lane, ego_start.s - ego_start.length, ego)?;
    let leader = leader_in_lane(at_start, to_lane, f.s, f.id);
    let f_end = at_end.iter().find(|v| v.id == f.id)?;
    let ego_end = at_end.iter().find(|v| v.id == ego)?;
    if f_end.lane != to_lane || f_end.s > ego_end.s - ego_end.length {
        return None;
    }
    Some(FollowerObs {
        v_start: f.v,
        v_end: f_end.v,
        ttc_start: ttc(&f, leader.as_ref()),
        ttc_end: ttc(f_end, Some(ego_end)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(id: i64, group: ImpactGroup, f: Option<(f64, f64, f64, f64)>) -> ImpactCase {
        ImpactCase {
            case_id: id,
            group,
            follower: f.map(|(v_start, v_end, ttc_start, ttc_end)| FollowerObs {
                v_start,
                v_end,
                ttc_start,
                ttc_end,
            }),
        }
    }

    #[test]
    fn safety_rule_every_branch() {
        use SafetyImpact::*;
        // start > 0, end < 0: positive
        assert_eq!(safety_impact(5.0, -3.0), Some(Positive));
        // start > 0, end = 0 (no leader at t_end) counts as end < 0: positive
        assert_eq!(safety_impact(5.0, 0.0), Some(Positive));
        // start ≤ 0, end > 0: negative (both start < 0 and start = 0)
        assert_eq!(safety_impact(-2.0, 4.0), Some(Negative));
        assert_eq!(safety_impact(0.0, 4.0), Some(Negative));
        // start ≤ 0, end < 0: none
        assert_eq!(safety_impact(-2.0, -4.0), Some(NoImpact));
        assert_eq!(safety_impact(0.0, -4.0), Some(NoImpact));
        // start ≤ 0, end = 0: none
        assert_eq!(safety_impact(0.0, 0.0), Some(NoImpact));
        assert_eq!(safety_impact(-1.0, 0.0), Some(NoImpact));
        // both > 0: sign of end − start
        assert_eq!(safety_impact(3.0, 8.0), Some(Positive));
        assert_eq!(safety_impact(8.0, 3.0), Some(Negative));
        assert_eq!(safety_impact(3.0, 3.0), Some(NoImpact));
        // not classified
        assert_eq!(safety_impact(f64::NAN, 3.0), None);
        assert_eq!(safety_impact(3.0, f64::INFINITY), None);
    }

    #[test]
    fn speed_change_rate_definition() {
        assert_eq!(speed_change_rate(20.0, 19.0), Some(-0.05));
        assert_eq!(speed_change_rate(20.0, 22.0), Some(0.1));
        assert_eq!(speed_change_rate(0.0, 2.0), None);
        assert_eq!(speed_change_rate(-1.0, 2.0), None);
        assert_eq!(speed_change_rate(f64::NAN, 2.0), None);
    }

    #[test]
    fn table_on_hand_built_cases() {
        use ImpactGroup::*;
        let cases = [
            // TN: rates −0.5 %, −1.5 %, −2.5 %, −3.5 %, +1 %, and one without follower
            case(1, Tn, Some((20.0, 19.9, 5.0, -1.0))), // positive
            case(2, Tn, Some((20.0, 19.7, -1.0, 2.0))), // negative
            case(3, Tn, Some((20.0, 19.5, 0.0, -2.0))), // none
            case(4, Tn, Some((20.0, 19.3, 4.0, 2.0))),  // negative
            case(5, Tn, Some((20.0, 20.2, 2.0, 0.0))),  // positive (end = 0)
            case(6, Tn, None),
            // FP: one rated at exactly −1 % (not below −1 %), one with v_start = 0 (not rated, still classified),
            // one with a NaN TTC (rated, not classified)
            case(7, Fp, Some((25.0, 24.75, 3.0, 3.0))), // none (equal TTCs)
            case(8, Fp, Some((0.0, 1.0, 3.0, 6.0))),    // positive
            case(9, Fp, Some((10.0, 9.0, f64::NAN, 1.0))), // −10 %, not classified
        ];
        let t = ImpactTable::compute(&cases);
        assert_eq!((t.tn.cases, t.tn.with_follower, t.tn.rated), (6, 5, 5));
        assert_eq!(t.tn.rate_below, [4, 3, 2, 1]);
        assert_eq!(t.tn.share_rate_below, [0.8, 0.6, 0.4, 0.2]);
        assert_eq!(t.tn.classified, 5);
        assert_eq!(t.tn.safety_counts, [2, 2, 1]);
        assert_eq!((t.tn.share_positive, t.tn.share_negative, t.tn.share_none), (0.4, 0.4, 0.2));
        assert_eq!(t.tn.rates.len(), 5);
        assert!((t.tn.rates[0] + 0.005).abs() < 1e-12);

        assert_eq!((t.fp.cases, t.fp.with_follower, t.fp.rated), (3, 3, 2));
        assert_eq!(t.fp.rate_below, [2, 1, 1, 1]);
        assert_eq!(t.fp.classified, 2);
        assert_eq!(t.fp.safety_counts, [1, 0, 1]);
        assert_eq!(t.fp.share_none, 0.5);
    }

    #[test]
    fn empty_groups_give_nan_shares_and_serialise() {
        let t = ImpactTable::compute(&[case(1, ImpactGroup::Tn, None)]);
        assert_eq!((t.tn.cases, t.tn.with_follower), (1, 0));
        assert!(t.tn.share_rate_below.iter().all(|s| s.is_nan()));
        assert!(t.fp.share_positive.is_nan() && t.fp.cases == 0);
        let json = serde_json::to_string(&t).unwrap();
        let back: ImpactTable = serde_json::from_str(&json).unwrap();
        assert!(back.fp.share_negative.is_nan());
        assert_eq!(back.tn.cases, 1);
    }

    fn v(id: i32, lane: i32, s: f64, speed: f64) -> VehicleAt {
        VehicleAt { id, lane, s, v: speed, length: 5.0 }
    }

    #[test]
    fn follower_is_the_nearest_vehicle_behind_in_the_target_lane() {
        // Ego 1 in lane 3 at s = 100 changing to lane 4; in lane 4: 2 at 80 (nearest behind), 3 at 50 (further
        // behind), 4 at 130 (ahead: the follower's leader); 5 in lane 3 behind the ego is not a candidate.
        let start = [
            v(1, 3, 100.0, 30.0),
            v(2, 4, 80.0, 32.0),
            v(3, 4, 50.0, 33.0),
            v(4, 4, 130.0, 28.0),
            v(5, 3, 90.0, 30.0),
        ];
        let end = [v(1, 4, 160.0, 31.0), v(2, 4, 140.0, 30.0)];
        let obs = observe_follower(&start, &end, 1, 4).unwrap();
        assert_eq!((obs.v_start, obs.v_end), (32.0, 30.0));
        // Start: gap to 4 = 130 − 5 − 80 = 45 m, closing 32 − 28 = 4 m/s → 11.25 s.
        assert!((obs.ttc_start - 11.25).abs() < 1e-12);
        // End: leader is the ego: gap 160 − 5 − 140 = 15 m, closing 30 − 31 = −1 → −15 s (opening).
        assert!((obs.ttc_end + 15.0).abs() < 1e-12);
    }

    #[test]
    fn no_follower_or_follower_gone_gives_none_and_no_leader_gives_zero_ttc() {
        let start = [v(1, 3, 100.0, 30.0), v(4, 4, 130.0, 28.0)];
        assert!(observe_follower(&start, &start, 1, 4).is_none(), "only a leader in the target lane");
        let start = [v(1, 3, 100.0, 30.0), v(2, 4, 80.0, 32.0)];
        let end = [v(1, 4, 160.0, 31.0)];
        assert!(observe_follower(&start, &end, 1, 4).is_none(), "follower left the window");
        let end = [v(1, 4, 160.0, 31.0), v(2, 4, 140.0, 30.0)];
        assert_eq!(observe_follower(&start, &end, 1, 4).unwrap().ttc_start, 0.0);
        assert_eq!(ttc(&v(2, 4, 80.0, 30.0), Some(&v(4, 4, 130.0, 30.0))), f64::MIN);
    }

    #[test]
    fn a_vehicle_alongside_is_not_the_follower_and_a_follower_that_overtook_is_dropped() {
        // Vehicle 6's front (97 m) is behind the ego's front (100 m) but ahead of its rear (95 m): alongside.
        let start = [v(1, 3, 100.0, 30.0), v(6, 4, 97.0, 30.0), v(2, 4, 80.0, 32.0)];
        let end = [v(1, 4, 160.0, 31.0), v(2, 4, 140.0, 30.0), v(6, 4, 150.0, 30.0)];
        assert_eq!(observe_follower(&start, &end, 1, 4).unwrap().v_start, 32.0, "vehicle 2, not 6");
        let end = [v(1, 4, 160.0, 31.0), v(2, 4, 170.0, 30.0)];
        assert!(observe_follower(&start, &end, 1, 4).is_none(), "the follower passed the ego");
        let end = [v(1, 4, 160.0, 31.0), v(2, 5, 140.0, 30.0)];
        assert!(observe_follower(&start, &end, 1, 4).is_none(), "the follower changed lane");
    }
}
