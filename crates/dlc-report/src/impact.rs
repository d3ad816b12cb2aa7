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
}
