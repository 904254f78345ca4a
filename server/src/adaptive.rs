//! Adaptive studies: a study with a `target` spends simulation time where its prediction needs it
//! (docs/api.md "Adaptive studies").
//!
//! A round is taken once the study's grid is in, and again whenever one of its promoted jobs ends
//! while fewer than `per_round` of them are open (so a promotion that finishes early frees its
//! place at once, [`due`]). The coordinator then assembles the
//! input from the best result of each input (the highest tier that ran, [`crate::studies::top_tier`]),
//! solves it with the study's draws and reads the 90 % interval of the target quantity at each
//! hematocrit. The study is done when the widest interval's half-width is within the tolerance, when
//! the promotion budget is spent, or when nothing is left to promote. Otherwise it ranks the inputs by
//! their share of the uncertainty at the widest hematocrit — the lift law by √(gᵀ C g) (g the
//! adjoint derivatives with respect to (ln ξ, α), C the law's stated covariance), each cc entry by
//! √(c_nc² + c_nw²) with c_b = |Σ_nodes ∂Q/∂node · ∂node/∂Δ_b| σ_b (the regridding's weights, σ_b
//! the entry's stated standard deviation) — and promotes the top ones, up to `per_round` open at a time: the same job
//! at the next tier (`"promote": "tier"`), or the entry's next release phase at its tier
//! (`"promote": "phases"`; a lift has no phases and is left as it is). Cell–platelet and
//! platelet–platelet entries do not reach the RBC quantities a target names and are never promoted.
//!
//! Every round's report (the intervals, the ranking's head, what was promoted) is written in the
//! same transaction as the next round's jobs ([`Store::advance_round`]): a coordinator killed at
//! any point finds on restart either both or neither, and the jobs are identified by their specs,
//! so nothing runs twice. The last round's solve is the study's one solve.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use hemoflux_core::theory::sensitivity;
use hemoflux_core::theory::{PreparedTheory, TheoryInput};
use hemoflux_jobs::field::FieldError;
use hemoflux_jobs::spec::{Axis, CollisionSweep, Fidelity, JobSpec, LiftSweep, SweepRequest};

use crate::store::{ResultRow, Store, SweepCounts};
use crate::studies::{self, StudyRequest};

/// The most promotion jobs a study may ask for.
pub const MAX_BUDGET_JOBS: u32 = 1000;
/// The most promotions per round.
pub const MAX_PER_ROUND: u32 = 64;
/// Draws per round when the study states no `uncertainty`.
pub const DEFAULT_DRAWS: usize = 200;
/// How many of the ranked inputs a round's report lists.
const REPORTED: usize = 10;

/// A quantity a target may name: the RBC profile's, the ones the adjoint differentiates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetQuantity {
    /// The cell-free layer l in µm.
    CflThicknessUm,
    /// l in a.
    CflThicknessA,
    /// The centerline volume fraction.
    CenterlinePhi,
}

impl TargetQuantity {
    /// Its name in the summaries' intervals.
    pub fn key(self) -> &'static str {
        match self {
            TargetQuantity::CflThicknessUm => "cfl_thickness_um",
            TargetQuantity::CflThicknessA => "cfl_thickness_a",
            TargetQuantity::CenterlinePhi => "centerline_phi",
        }
    }

    /// Which of [`sensitivity::QUANTITIES`] it is, and the factor from that one's units to its own.
    fn derivative(self, a_um: f64) -> (usize, f64) {
        match self {
            TargetQuantity::CflThicknessUm => (0, a_um),
            TargetQuantity::CflThicknessA => (0, 1.0),
            TargetQuantity::CenterlinePhi => (1, 1.0),
        }
    }
}

/// How a round refines an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Promote {
    /// The same job at the next tier (draft → standard → fine).
    #[default]
    Tier,
    /// The entry's next release phase at its tier; the lift is not refined.
    Phases,
}

/// A study's `target`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyTarget {
    /// The quantity whose interval is to shrink.
    pub quantity: TargetQuantity,
    /// The half-width of the 90 % interval to reach at every hematocrit, in the quantity's units.
    pub tolerance: f64,
    /// The most jobs the refinement may add (1 to [`MAX_BUDGET_JOBS`]; default 16).
    #[serde(default = "default_budget")]
    pub budget_jobs: u32,
    /// Promotions per round (1 to [`MAX_PER_ROUND`]; default 4).
    #[serde(default = "default_per_round")]
    pub per_round: u32,
    /// How an input is refined (default `tier`).
    #[serde(default)]
    pub promote: Promote,
    /// The highest tier a promotion reaches (default standard: the fine tier is the reference
    /// tier, at many times the cost).
    #[serde(default = "default_top")]
    pub max_fidelity: Fidelity,
}

fn default_top() -> Fidelity {
    Fidelity::Standard
}

fn default_budget() -> u32 {
    16
}

fn default_per_round() -> u32 {
    4
}

impl StudyTarget {
    /// Checks every field, naming it.
    pub fn validate(&self) -> Result<(), FieldError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(FieldError::new(
                "target.tolerance",
                format!("must be a finite number > 0, got {}", self.tolerance),
            ));
        }
        for (field, v, max) in [
            ("target.budget_jobs", self.budget_jobs, MAX_BUDGET_JOBS),
            ("target.per_round", self.per_round, MAX_PER_ROUND),
        ] {
            if !(1..=max).contains(&v) {
                return Err(FieldError::new(
                    field,
                    format!("must lie in [1, {max}], got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// The interval of the target quantity at one hematocrit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HtInterval {
    /// Hematocrit.
    pub ht: f64,
    /// The quantity of the solve itself (the inputs as assembled, no draw).
    pub value: Option<f64>,
    /// 5 %, 50 % and 95 % quantiles over the solved draws (`None` when none solved).
    pub low: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// 95 %.
    pub high: Option<f64>,
    /// (high − low)/2.
    pub half_width: Option<f64>,
}

/// The target quantity's interval at each solved hematocrit of a study's solve.
pub fn intervals(profile: &Value, quantity: TargetQuantity) -> Vec<HtInterval> {
    let summaries = profile["summaries"].as_array().cloned().unwrap_or_default();
    summaries
        .iter()
        .filter_map(|s| {
            let ht = s["ht"].as_f64()?;
            let q = &s["uncertainty"]["quantities"][quantity.key()];
            let (low, median, high) = (q["low"].as_f64(), q["median"].as_f64(), q["high"].as_f64());
            Some(HtInterval {
                ht,
                value: s[quantity.key()].as_f64(),
                low,
                median,
                high,
                half_width: low.zip(high).map(|(l, h)| 0.5 * (h - l)),
            })
        })
        .collect()
}

/// The widest interval: the hematocrit that decides, and its half-width (infinite where no draw
/// solved).
fn widest(intervals: &[HtInterval]) -> Option<(f64, f64)> {
    intervals
        .iter()
        .map(|i| (i.ht, i.half_width.unwrap_or(f64::INFINITY)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// One input of the prediction, ranked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// `lift`, or `cc z0=… dy=… dz=…`.
    pub input: String,
    /// The study role of its jobs.
    pub role: String,
    /// The job it would be refined from (of the best tier that ran, its lowest phase).
    pub job_id: String,
    /// Its tier.
    pub fidelity: String,
    /// Its release phases that ran.
    pub phases: Vec<u32>,
    /// Its share of the quantity's spread, in the quantity's units (module documentation).
    pub contribution: f64,
    #[serde(skip)]
    spec: Value,
}

/// The inputs of a study's prediction ranked by their contribution at `ht`, largest first.
///
/// # Errors
/// The input does not solve at `ht`, or its sensitivities cannot be taken.
pub fn ranked(
    request: &StudyRequest,
    target: &StudyTarget,
    results: &[(String, Vec<ResultRow>)],
    input: &Value,
    ht: f64,
) -> Result<Vec<Candidate>, String> {
    let theory = TheoryInput::from_json(&input.to_string()).map_err(|e| e.to_string())?;
    let prepared = PreparedTheory::new(&theory).map_err(|e| e.to_string())?;
    let s = sensitivity::sensitivities(&prepared, &[ht], theory.d_bar)
        .map_err(|e| e.to_string())?
        .remove(0);
    let (q, scale) = target.quantity.derivative(theory.physics.a_um);
    let derivative = |name: &str| {
        s.parameters
            .iter()
            .find(|p| p.parameter == name)
            .map_or(0.0, |p| p.derivative[q] * scale)
    };
    let of = |role: &str| studies::role_rows(results, role);
    let mut out = Vec::new();
    // The lift law: its run of the lowest start, as the assembly takes it.
    let lift_rows = of("lift");
    if let (Ok(law), Some(u)) = (studies::lift_law(&lift_rows), &theory.uncertainty) {
        if let (Some(c), Some(row)) = (
            u.lift_covariance,
            lift_rows
                .iter()
                .find(|r| r.output.is_some() && r.spec["z0"].as_f64() == Some(law.z0)),
        ) {
            let g = [law.xi * derivative("lift.xi"), derivative("lift.alpha")];
            let var = g[0] * g[0] * c[0][0] + 2.0 * g[0] * g[1] * c[0][1] + g[1] * g[1] * c[1][1];
            out.push(candidate(
                "lift".into(),
                "lift",
                row,
                vec![],
                var.max(0.0).sqrt(),
            ));
        }
    }
    // The cc entries, through the regridding's weights on the table's nodes. A tier promotion
    // removes an entry's tier error as well as its own spread, so with `tier` its σ carries the
    // tier error the assembly gave it; more phases leave the tier error where it is.
    let cc = of("cc");
    let entries = studies::entries(&cc)?;
    let tier_error = match target.promote {
        Promote::Tier => studies::role_tier_error(results, &["cc"])?,
        Promote::Phases => None,
    };
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    for e in &entries {
        let is = |x: &studies::Entry| same(x.z0, e.z0) && same(x.dy, e.dy) && same(x.dz, e.dz);
        let w = studies::regridded(request.lz, &cc, None, |x| {
            if is(x) {
                [1.0, 1.0]
            } else {
                [0.0, 0.0]
            }
        })?;
        let mut sum = [0.0; 2];
        for (b, (body, nodes)) in [("near_center", &w.near_center), ("near_wall", &w.near_wall)]
            .into_iter()
            .enumerate()
        {
            for (iz, plane) in nodes.iter().enumerate() {
                for (iy, row) in plane.iter().enumerate() {
                    for (idz, &weight) in row.iter().enumerate() {
                        if weight != 0.0 {
                            let name = format!("tables.cc.{body}[{iz}][{iy}][{idz}]");
                            sum[b] += derivative(&name) * weight;
                        }
                    }
                }
            }
        }
        let tier = match &tier_error {
            Some(t) if studies::tier_rank(&e.fidelity) < studies::tier_rank(&t.top) => t.rms,
            _ => [0.0; 2],
        };
        let sigma = [0, 1].map(|k| e.standard_error[k].hypot(e.late_change[k]).hypot(tier[k]));
        let contribution = (sum[0].abs() * sigma[0]).hypot(sum[1].abs() * sigma[1]);
        let Some(row) = cc
            .iter()
            .filter(|r| {
                r.output.is_some()
                    && [("z0", e.z0), ("dy", e.dy), ("dz", e.dz)]
                        .iter()
                        .all(|(k, v)| r.spec[*k].as_f64().is_some_and(|x| same(x, *v)))
            })
            .min_by_key(|r| r.spec["phase"].as_u64().unwrap_or(0))
        else {
            continue;
        };
        let name = format!("cc z0={} dy={} dz={}", e.z0, e.dy, e.dz);
        out.push(candidate(name, "cc", row, e.phases.clone(), contribution));
    }
    out.sort_by(|a, b| b.contribution.total_cmp(&a.contribution));
    Ok(out)
}

fn candidate(input: String, role: &str, row: &ResultRow, phases: Vec<u32>, c: f64) -> Candidate {
    Candidate {
        input,
        role: role.to_string(),
        job_id: row.job_id.clone(),
        fidelity: row.spec["fidelity"].as_str().unwrap_or("").to_string(),
        phases,
        contribution: c,
        spec: row.spec.clone(),
    }
}

/// The job that refines `c`, if any (module documentation).
fn refinement(c: &Candidate, promote: Promote, top: Fidelity) -> Option<JobSpec> {
    let mut job: JobSpec = serde_json::from_value(c.spec.clone()).ok()?;
    let next = |f: Fidelity| match f {
        Fidelity::Draft => Some(Fidelity::Standard),
        Fidelity::Standard => Some(Fidelity::Fine),
        Fidelity::Fine => None,
    };
    match (&mut job, promote) {
        (JobSpec::Lift { fidelity, .. } | JobSpec::Collision { fidelity, .. }, Promote::Tier) => {
            *fidelity = next(*fidelity).filter(|f| *f <= top)?;
        }
        (JobSpec::Collision { phase, .. }, Promote::Phases) => {
            let top = c.phases.iter().copied().max().unwrap_or(0);
            if top + 1 >= hemoflux_core::scene::collision::MAX_PHASES {
                return None;
            }
            *phase = top + 1;
        }
        _ => return None,
    }
    Some(job)
}

/// A sweep request naming one promoted job's point (its jobs are that job alone).
fn sweep_of(job: &JobSpec, priority: i64) -> Option<SweepRequest> {
    Some(match job.clone() {
        JobSpec::Lift {
            lz,
            ca,
            z0,
            fidelity,
            t_star_max,
            orientation,
        } => SweepRequest::Lift(LiftSweep {
            lz,
            ca: Axis::List(vec![ca]),
            z0: Axis::List(vec![z0]),
            fidelity,
            t_star_max,
            orientation,
            name: None,
            priority,
        }),
        JobSpec::Collision {
            pair,
            lz,
            ca,
            z0,
            dy,
            dz,
            dx,
            dx_end,
            sphere_diameter_um,
            fidelity,
            orientation,
            phase,
            settle_time,
            roughness,
        } => SweepRequest::Collision(CollisionSweep {
            pair,
            lz,
            ca: Axis::List(vec![ca]),
            z0: Axis::List(vec![z0]),
            dy: Axis::List(vec![dy]),
            dz: Axis::List(vec![dz]),
            dx,
            dx_end,
            sphere_diameter_um,
            fidelity,
            orientation,
            phases: phase + 1,
            settle_time,
            roughness,
            name: None,
            priority,
        }),
        JobSpec::Probe { .. } => return None,
    })
}

/// What a check of an adaptive study whose jobs are all in decides.
#[derive(Debug)]
pub enum Next {
    /// A new round was queued (or another check queued it): the study runs on.
    Continue,
    /// The study ends with this solve; `adaptive` goes into its profile.
    Stop(Value),
}

/// Whether a running adaptive study with jobs still open takes a round now: its grid is in, fewer
/// than `per_round` promoted jobs are open, the budget is not spent, and a job has ended since the
/// last round (so a promotion that finishes early frees its place at once, and a check that finds
/// nothing new does nothing).
///
/// # Errors
/// The store's.
pub async fn due(store: &Store, id: i64, counts: &SweepCounts) -> anyhow::Result<bool> {
    let Some(row) = store.study(id).await? else {
        return Ok(false);
    };
    let Some(target) = row
        .request
        .get("target")
        .and_then(|t| serde_json::from_value::<StudyTarget>(t.clone()).ok())
    else {
        return Ok(false);
    };
    let in_flight = store.refinement_in_flight(id).await?;
    if counts.queued + counts.leased > in_flight || in_flight >= i64::from(target.per_round) {
        return Ok(false);
    }
    let rounds = store.study_rounds(id).await?;
    let Some(last) = rounds.last() else {
        return Ok(false);
    };
    let promoted: usize = rounds.iter().map(promotions).sum();
    let ended = counts.done + counts.failed;
    Ok(promoted < target.budget_jobs as usize && Some(ended) > last["ended"].as_i64())
}

fn promotions(report: &Value) -> usize {
    report["promoted"].as_array().map_or(0, Vec::len)
}

/// The study's CPU time so far, in core-hours, and its jobs.
fn spent(results: &[(String, Vec<ResultRow>)]) -> (f64, usize) {
    let rows = results.iter().flat_map(|(_, r)| r);
    let seconds: f64 = rows.clone().filter_map(|r| r.cpu_seconds).sum();
    (seconds / 3600.0, rows.count())
}

/// Decides an adaptive study's next step after the solve `profile` of its current results
/// (module documentation), queuing the next round's jobs through the store when it goes on.
///
/// # Errors
/// The store's; a refinement that cannot be ranked stops the study with its reason instead.
pub async fn next(
    store: &Store,
    id: i64,
    request: &StudyRequest,
    target: &StudyTarget,
    results: &[(String, Vec<ResultRow>)],
    input: &Value,
    profile: &Value,
) -> anyhow::Result<Next> {
    let started = std::time::Instant::now();
    let rounds = store.study_rounds(id).await?;
    let round = rounds.len() as i64;
    let promoted_so_far: usize = rounds.iter().map(promotions).sum();
    let in_flight = store.refinement_in_flight(id).await? as usize;
    let ended = results
        .iter()
        .flat_map(|(_, rows)| rows)
        .filter(|r| r.state == "done" || r.state == "failed")
        .count();
    let found = intervals(profile, target.quantity);
    let (core_hours, jobs) = spent(results);
    let mut report = json!({
        "round": round,
        "jobs": jobs,
        "ended": ended,
        "in_flight": in_flight,
        "core_hours": core_hours,
        "quantity": target.quantity.key(),
        "intervals": found,
        "half_width": widest(&found).map(|w| w.1).filter(|w| w.is_finite()),
    });
    let stop = |mut report: Value, why: &str, reached: bool| {
        report["seconds"] = json!(started.elapsed().as_secs_f64());
        let mut all = rounds.clone();
        all.push(report);
        Next::Stop(json!({
            "target": target,
            "reached": reached,
            "stopped": why,
            "promoted_jobs": promoted_so_far,
            "jobs": jobs,
            "core_hours": core_hours,
            "rounds": all,
        }))
    };
    let Some((ht, half_width)) = widest(&found) else {
        return Ok(stop(report, "no hematocrit solved", false));
    };
    if half_width <= target.tolerance {
        return Ok(stop(report, "tolerance reached", true));
    }
    let left = (target.budget_jobs as usize)
        .saturating_sub(promoted_so_far)
        .min((target.per_round as usize).saturating_sub(in_flight));
    if left == 0 && in_flight == 0 {
        return Ok(stop(report, "budget spent", false));
    }
    let (r, t, res, inp) = (
        request.clone(),
        target.clone(),
        results.to_vec(),
        input.clone(),
    );
    let ranking = tokio::task::spawn_blocking(move || ranked(&r, &t, &res, &inp, ht)).await?;
    let ranking = match ranking {
        Ok(v) => v,
        Err(e) => {
            return Ok(stop(
                report,
                &format!("the inputs could not be ranked: {e}"),
                false,
            ))
        }
    };
    let present: std::collections::HashSet<&str> = results
        .iter()
        .flat_map(|(_, rows)| rows.iter().map(|r| r.job_id.as_str()))
        .collect();
    // A tier promotion that did not halve its input's contribution shows that the spread is not
    // the tier's (the lift law's fit windows disagree at every tier): that input is not promoted
    // again.
    let earlier: Vec<(String, String, f64)> = rounds
        .iter()
        .flat_map(|r| r["promoted"].as_array().cloned().unwrap_or_default())
        .filter_map(|p| {
            Some((
                p["input"].as_str()?.to_string(),
                p["spec"]["fidelity"].as_str()?.to_string(),
                p["contribution"].as_f64()?,
            ))
        })
        .collect();
    let settled_by_tier = |c: &Candidate| {
        target.promote == Promote::Tier
            && earlier.iter().any(|(input, fidelity, before)| {
                *input == c.input && *fidelity == c.fidelity && c.contribution > 0.5 * before
            })
    };
    let mut chosen = Vec::new();
    let mut promoted = Vec::new();
    let mut kept = Vec::new();
    for c in &ranking {
        if chosen.len() >= left {
            break;
        }
        if settled_by_tier(c) {
            kept.push(
                json!({ "input": c.input, "fidelity": c.fidelity, "contribution": c.contribution }),
            );
            continue;
        }
        let Some(job) = refinement(c, target.promote, target.max_fidelity) else {
            continue;
        };
        let job_id = job.id();
        if present.contains(job_id.as_str()) {
            continue;
        }
        let Some(sweep) = sweep_of(&job, request.priority) else {
            continue;
        };
        promoted.push(json!({
            "input": c.input,
            "from_job": c.job_id,
            "job_id": job_id,
            "spec": job,
            "contribution": c.contribution,
        }));
        let role: &'static str = if c.role == "lift" { "lift" } else { "cc" };
        chosen.push((role, sweep, vec![job]));
    }
    report["evaluated_at_ht"] = json!(ht);
    report["ranked"] = json!(ranking.iter().take(REPORTED).collect::<Vec<_>>());
    report["promoted"] = json!(promoted);
    report["not_promoted_again"] = json!(kept);
    if chosen.is_empty() && in_flight == 0 {
        return Ok(stop(report, "nothing left to promote", false));
    }
    report["seconds"] = json!(started.elapsed().as_secs_f64());
    if store.advance_round(id, round, &report, &chosen).await? {
        tracing::info!(
            study = id,
            round,
            half_width,
            promoted = chosen.len(),
            "adaptive round ended"
        );
    }
    Ok(Next::Continue)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each field out of range is refused naming it; the defaults hold.
    #[test]
    fn targets_are_checked_field_by_field() {
        let t: StudyTarget =
            serde_json::from_str(r#"{"quantity": "cfl_thickness_um", "tolerance": 0.1}"#).unwrap();
        assert_eq!(
            (t.budget_jobs, t.per_round, t.promote),
            (16, 4, Promote::Tier)
        );
        t.validate().unwrap();
        let field = |f: &dyn Fn(&mut StudyTarget)| {
            let mut bad = t.clone();
            f(&mut bad);
            bad.validate().unwrap_err().field
        };
        for tol in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            assert_eq!(field(&|t| t.tolerance = tol), "target.tolerance");
        }
        assert_eq!(field(&|t| t.budget_jobs = 0), "target.budget_jobs");
        assert_eq!(
            field(&|t| t.budget_jobs = MAX_BUDGET_JOBS + 1),
            "target.budget_jobs"
        );
        assert_eq!(field(&|t| t.per_round = 0), "target.per_round");
        assert_eq!(
            field(&|t| t.per_round = MAX_PER_ROUND + 1),
            "target.per_round"
        );
    }

    fn tier_and_phase(job: &JobSpec) -> (Fidelity, u32) {
        match job {
            JobSpec::Collision {
                fidelity, phase, ..
            } => (*fidelity, *phase),
            other => panic!("not a collision: {other:?}"),
        }
    }

    /// A tier promotion is the same job one tier up, and none above fine; a phase promotion is the
    /// entry's next phase at its tier, and a lift has none.
    #[test]
    fn refinements_are_the_next_tier_or_the_next_phase() {
        let collision = json!({
            "kind": "collision", "pair": "cc", "lz": 12.0, "ca": 1.0, "z0": 4.0, "dy": 0.0,
            "dz": 2.5, "dx": 4.0, "dx_end": 4.0, "fidelity": "draft"
        });
        let c = |spec: Value, phases: Vec<u32>| Candidate {
            input: "x".into(),
            role: "cc".into(),
            job_id: "j".into(),
            fidelity: spec["fidelity"].as_str().unwrap().into(),
            phases,
            contribution: 1.0,
            spec,
        };
        let up = refinement(
            &c(collision.clone(), vec![0]),
            Promote::Tier,
            Fidelity::Fine,
        )
        .unwrap();
        assert_eq!(tier_and_phase(&up), (Fidelity::Standard, 0));
        let mut fine = collision.clone();
        fine["fidelity"] = json!("fine");
        assert!(refinement(&c(fine, vec![0]), Promote::Tier, Fidelity::Fine).is_none());
        let mut standard = collision.clone();
        standard["fidelity"] = json!("standard");
        assert!(
            refinement(&c(standard, vec![0]), Promote::Tier, Fidelity::Standard).is_none(),
            "no promotion above max_fidelity"
        );
        let more = refinement(
            &c(collision.clone(), vec![0, 1]),
            Promote::Phases,
            Fidelity::Standard,
        )
        .unwrap();
        assert_eq!(tier_and_phase(&more), (Fidelity::Draft, 2));
        let lift = json!({"kind": "lift", "lz": 12.0, "ca": 1.0, "z0": 2.0, "fidelity": "draft"});
        assert!(refinement(&c(lift.clone(), vec![]), Promote::Phases, Fidelity::Fine).is_none());
        assert!(matches!(
            refinement(&c(lift, vec![]), Promote::Tier, Fidelity::Standard),
            Some(JobSpec::Lift {
                fidelity: Fidelity::Standard,
                ..
            })
        ));
        // The sweep that carries a promoted job names its point and holds it.
        let sweep = sweep_of(&more, 0).unwrap();
        assert!(sweep.expand().unwrap().contains(&more));
    }
}
