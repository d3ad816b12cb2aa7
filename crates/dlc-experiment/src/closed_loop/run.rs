//! Running the closed loop: every policy at every share of controlled vehicles on every traffic seed (the
//! MOBIL reference once per seed), each run the same recordings and duration of fresh traffic, in parallel
//! over runs; then each outcome's mean over seeds with its 95 % interval, per policy and share.

use dlc_report::{ClosedLoop, ClosedLoopCollision, ClosedLoopRow, Estimate, LaneEstimate, N_OUTCOMES};
use dlc_sim::{LaneChangePolicy, MobilPolicy, PolicyStats, SimConfig, TrafficOutcomes};
use rayon::prelude::*;

use super::policy::{KeepShare, ModelPolicy, ModelPolicyCounts, controlled};
use super::spec::{ClosedLoopSpec, Policy, PolicyKind, Rule};
use crate::observer::{Observer, Units};
use crate::{ExperimentError, Result};

/// One run: a policy at a share (None: the reference, nobody controlled) on one traffic seed.
#[derive(Debug, Clone, Copy)]
struct Job<'a> {
    policy: &'a Policy,
    share: Option<f64>,
    seed: u64,
}

/// What one run measured, its recordings added up.
#[derive(Debug, Clone)]
struct RunResult {
    outcomes: TrafficOutcomes,
    stats: PolicyStats,
    model: Option<ModelPolicyCounts>,
}

/// The simulator of the fresh traffic: the world's, with the traffic seed, recordings and duration.
pub(crate) fn traffic_config(world: &SimConfig, spec: &ClosedLoopSpec, seed: u64) -> SimConfig {
    SimConfig { seed, recordings: spec.recordings, duration_s: spec.duration_s, ..world.clone() }
}

/// Simulates one job's recordings with its policy.
fn run_job(world: &SimConfig, spec: &ClosedLoopSpec, job: Job<'_>) -> Result<RunResult> {
    let cfg = traffic_config(world, spec, job.seed);
    let share = job.share.unwrap_or(0.0);
    let mut outcomes = TrafficOutcomes::default();
    let mut stats = PolicyStats::default();
    let fail = |message: String| ExperimentError::ClosedLoop { policy: job.policy.name.clone(), message };
    let mut model = match &job.policy.kind {
        PolicyKind::Model { dir, .. } => Some(ModelPolicy::load(dir, share, job.seed).map_err(fail)?),
        PolicyKind::Rule(_) => None,
    };
    for id in 1..=spec.recordings as u32 {
        let is_controlled = |uid: u32| job.share.is_some() && controlled(job.seed, id, uid, share);
        let mut keep = KeepShare::new(share, job.seed);
        let policy: &mut dyn LaneChangePolicy = match (&job.policy.kind, model.as_mut()) {
            (_, Some(m)) => {
                m.start_recording();
                m
            }
            (PolicyKind::Rule(Rule::Keep), None) => &mut keep,
            _ => &mut MobilPolicy,
        };
        let (o, s) = dlc_sim::simulate_recording_outcomes(&cfg, id, policy, &is_controlled);
        outcomes.add(&o);
        stats.add(&s);
        if let Some(e) = model.as_ref().and_then(|m| m.error()) {
            return Err(fail(e.to_string()));
        }
    }
    Ok(RunResult { outcomes, stats, model: model.map(|m| m.counts()) })
}

/// The outcomes of a run in [`dlc_report::OUTCOMES`]' order.
fn outcome_values(r: &RunResult) -> [f64; N_OUTCOMES] {
    let o = &r.outcomes;
    [
        o.mean_speed_kmh(),
        o.throughput_per_lane_h(),
        o.lane_changes_per_vehicle_km(),
        o.controlled_discretionary_per_vehicle_km(),
        o.hard_braking_share(),
        o.comfort_braking_share(),
        1000.0 * o.ttc_exposure_per_vehicle_km(),
        o.collisions.len() as f64,
        r.stats.vetoed() as f64 / o.controlled_vehicle_km,
    ]
}

/// Runs the closed loop of `spec` with `policies` in the world simulated by `world` (`describe`: it in
/// words), counting finished runs on `obs`.
pub fn run_closed_loop(
    world: &SimConfig,
    describe: &str,
    spec: &ClosedLoopSpec,
    policies: &[Policy],
    obs: &dyn Observer,
) -> Result<ClosedLoop> {
    let mut jobs: Vec<Job<'_>> = Vec::new();
    for p in policies {
        for share in spec.shares_of(matches!(p.kind, PolicyKind::Rule(Rule::Mobil))) {
            for &seed in &spec.seeds {
                jobs.push(Job { policy: p, share, seed });
            }
        }
    }
    let counter = obs.counter("closed loop: runs", jobs.len() as u64, Units::Items);
    let results: Vec<Result<RunResult>> = jobs
        .par_iter()
        .map(|&job| {
            let r = run_job(world, spec, job);
            counter.advance(1);
            r
        })
        .collect();
    drop(counter);
    let results = results.into_iter().collect::<Result<Vec<_>>>()?;

    let mut rows = Vec::new();
    let mut per_seed: Vec<Vec<[f64; N_OUTCOMES]>> = Vec::new();
    let mut collisions = Vec::new();
    let mut k = 0;
    while k < jobs.len() {
        let (policy, share) = (jobs[k].policy, jobs[k].share);
        let n = spec.seeds.len();
        let runs = &results[k..k + n];
        for (job, r) in jobs[k..k + n].iter().zip(runs) {
            collisions.extend(r.outcomes.collisions.iter().map(|c| ClosedLoopCollision {
                policy: policy.name.clone(),
                share,
                seed: job.seed,
                recording: c.recording,
                tracks: c.tracks,
                frame: c.frame,
            }));
        }
        let values: Vec<[f64; N_OUTCOMES]> = runs.iter().map(outcome_values).collect();
        let outcomes =
            (0..N_OUTCOMES).map(|i| Estimate::of(&values.iter().map(|v| v[i]).collect::<Vec<_>>())).collect();
        let mut lane_keys: Vec<u8> =
            runs.iter().flat_map(|r| r.outcomes.lanes.iter().map(|l| l.lane_from_right)).collect();
        lane_keys.sort_unstable();
        lane_keys.dedup();
        let lanes = lane_keys
            .into_iter()
            .map(|key| {
                let of = |f: fn(&dlc_sim::LaneOutcome) -> f64| {
                    let v: Vec<f64> = runs
                        .iter()
                        .map(|r| {
                            r.outcomes.lanes.iter().find(|l| l.lane_from_right == key).map_or(f64::NAN, f)
                        })
                        .collect();
                    Estimate::of(&v)
                };
                LaneEstimate {
                    lane_from_right: key,
                    mean_speed_kmh: of(|l| l.mean_speed_kmh()),
                    throughput_per_h: of(|l| l.throughput_per_h()),
                }
            })
            .collect();
        let proposed: Vec<f64> = runs
            .iter()
            .filter_map(|r| r.model.map(|m| m.changes_proposed as f64 / m.by_model as f64))
            .collect();
        rows.push(ClosedLoopRow {
            policy: policy.name.clone(),
            decides: policy.decides(),
            share,
            outcomes,
            lanes,
            proposed_share: (!proposed.is_empty()).then(|| Estimate::of(&proposed)),
            vs_reference: None,
        });
        per_seed.push(values);
        k += n;
    }
    // Each row against the reference on the same seeds (jobs list the seeds in one order for every row).
    if let Some(r) = rows.iter().position(|r| r.share.is_none()) {
        let reference = per_seed[r].clone();
        for (row, values) in rows.iter_mut().zip(&per_seed) {
            if row.share.is_none() {
                continue;
            }
            row.vs_reference = Some(
                (0..N_OUTCOMES)
                    .map(|i| {
                        let d: Vec<f64> = values.iter().zip(&reference).map(|(v, m)| v[i] - m[i]).collect();
                        Estimate::of(&d)
                    })
                    .collect(),
            );
        }
    }
    // The reference rows first.
    rows.sort_by_key(|r| r.share.is_some());
    Ok(ClosedLoop {
        world: describe.to_string(),
        recordings: spec.recordings,
        duration_s: spec.duration_s,
        seeds: spec.seeds.clone(),
        shares: spec.shares.clone(),
        rows,
        collisions,
    })
}
