//! Studies: one prediction end to end. A study names a channel (L_z), a capillary number, a tier,
//! hematocrits and optionally a trace species; it becomes the sweeps that prediction needs (the lift
//! of one RBC, and the cc table, with platelets also the cp, pc and pp tables), and when every job
//! of them is done the coordinator assembles the theory's input from their results and solves the
//! profiles, once.
//!
//! Assembly (seed §II.D, §III.B, §IV.C):
//! - the lift law is the power-law fit ξ γ̇0/z^α of the lift run from the lowest start that
//!   produced a fit;
//! - each table is [`cached_table`]: [`hemoflux_core::scene::table::regrid`] of the collisions that
//!   ran, on the axes `z` (0.5 to the highest start in steps of 0.5) and `dy`, `dz` (the distinct
//!   separations of the results, so a start the grid left out for a pair leaves no column of
//!   zeros); tables.cp takes its `near_center` (the platelet near the center) from the cp sweep and
//!   its `near_wall` (the platelet near the wall) from the pc sweep, and for spheres from the cs and
//!   sc sweeps likewise. Beyond a grid's last separation below the cutoff R, Δ decays linearly to
//!   zero at R, the theory's rule for every table (docs/theory-input.md).
//!
//! Grids: a start (z0, δz) whose near-wall body would begin closer to the wall than its scene allows
//! is left out of that pair's sweep rather than refused, so one grid serves every pair.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use hemoflux_core::scene::table::{regrid, PairOutcome};
use hemoflux_core::theory::uncertainty::{self, EntrySigmas, UncertaintyRequest};
use hemoflux_core::theory::{PreparedTheory, TheoryError, TheoryInput};

use crate::adaptive::{self, StudyTarget};
use crate::profile_output;
use crate::store::{ResultRow, Store, StudyEnd, SweepCounts};
use hemoflux_jobs::field::{FieldError, RefusalKind};
use hemoflux_jobs::spec::{
    Axis, CollisionSweep, Fidelity, JobSpec, LiftSweep, Orientation, Pair, SweepRequest,
};

/// The theory's element size (and its integration step) for a study's solve, in a: a/48. A
/// study's tables end in a sharp peak of φ near their last height and a boundary layer at the
/// centerline; on the demo's tables the largest |φ_i − (φ_{i−1} + φ_{i+1})/2| is 1.51 % of max φ
/// at the theory's default a/16 (Ht 30 %), 0.48 % at a/32, 0.29 % at a/48 and 0.19 % at a/64, while
/// l moves by 0.5 % (docs/theory.md "Element size"). Solving costs 0.5 s for three hematocrits.
pub const ELEMENT_SIZE: f64 = 1.0 / 48.0;

/// The trace species of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "species", rename_all = "snake_case", deny_unknown_fields)]
pub enum TraceSpecies {
    /// Platelets (2.8 × 0.7 µm): adds the cp, pc and pp sweeps.
    Platelet,
    /// Rigid spheres: adds the cs and sc sweeps (a sphere of this diameter near the center or near
    /// the wall, beside a cell).
    Sphere {
        /// Diameter in µm.
        diameter_um: f64,
    },
}

/// Grid overrides of a study (every field optional; [`StudyGrid::defaults`] fills the rest).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridRequest {
    /// Release heights of the lift runs.
    #[serde(default)]
    pub lift_z0: Option<Axis>,
    /// The lift runs' t* budget.
    #[serde(default)]
    pub t_star_max: Option<f64>,
    /// Heights of the near-center body.
    #[serde(default)]
    pub z0: Option<Axis>,
    /// Spanwise offsets.
    #[serde(default)]
    pub dy: Option<Axis>,
    /// Wall-normal offsets.
    #[serde(default)]
    pub dz: Option<Axis>,
    /// Streamwise start offset.
    #[serde(default)]
    pub dx: Option<f64>,
    /// Separation after passing at which a collision stops.
    #[serde(default)]
    pub dx_end: Option<f64>,
    /// The cells' orientation at release, in the lift and in every collision with a cell.
    #[serde(default)]
    pub orientation: Option<Orientation>,
    /// Release phases per table entry (1 to 64; each phase one job of every collision sweep).
    #[serde(default)]
    pub phases: Option<u32>,
    /// How long each cell–cell pass may be followed past δx_end until its Δ settles, in 1/γ̇c
    /// (0 to 1000; default 0: stop at δx_end). Pairs with a platelet or a sphere are not continued.
    #[serde(default)]
    pub settle_time: Option<f64>,
    /// Rough contact between the platelets of the pp passes: the roughness height in a, in
    /// (0, 0.1] (docs/collision.md "Rough contact"; default none: smooth platelets).
    #[serde(default)]
    pub roughness: Option<f64>,
}

/// `POST /v1/studies`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyRequest {
    /// Channel height, in a.
    pub lz: f64,
    /// Capillary number.
    pub ca: f64,
    /// Fidelity tier of every job.
    pub fidelity: Fidelity,
    /// Hematocrits to solve for.
    pub ht: Vec<f64>,
    /// Trace species (default none: RBCs only).
    #[serde(default)]
    pub trace: Option<TraceSpecies>,
    /// Grid overrides.
    #[serde(default)]
    pub grid: GridRequest,
    /// The multibody diffusivity D̄ of the theory (D = D̄ a² γ̇; docs/theory-input.md). Default 0.
    #[serde(default)]
    pub d_bar: f64,
    /// Higher runs first. Default 0.
    #[serde(default)]
    pub priority: i64,
    /// Error bars on the profiles: draws of the assembled input's stated uncertainties
    /// (docs/theory.md "Error bars"). Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<StudyUncertainty>,
    /// A label for people, as a sweep's ([`hemoflux_jobs::spec::check_name`]). Not part of the
    /// study's jobs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// An adaptive study's target ([`crate::adaptive`]): refine the inputs that matter most until
    /// the quantity's interval is this narrow or the budget is spent. Default none: the grid is
    /// run once.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<StudyTarget>,
}

/// A study's `uncertainty`: how many draws, from which seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyUncertainty {
    /// Draws, 1 to [`hemoflux_core::theory::uncertainty::MAX_DRAWS`].
    pub draws: usize,
    /// The generator's seed. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_seed() -> u64 {
    1
}

impl StudyUncertainty {
    /// The theory's request for these draws.
    pub fn request(&self) -> UncertaintyRequest {
        UncertaintyRequest {
            draws: self.draws,
            seed: self.seed,
        }
    }
}

/// The grid a study runs on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyGrid {
    /// Lift release heights.
    pub lift_z0: Vec<f64>,
    /// Lift t* budget (`None`: the scene's).
    pub t_star_max: Option<f64>,
    /// Near-center starts.
    pub z0: Vec<f64>,
    /// Spanwise offsets.
    pub dy: Vec<f64>,
    /// Wall-normal offsets.
    pub dz: Vec<f64>,
    /// Streamwise start offset.
    pub dx: f64,
    /// Stop separation (`None`: the scene's).
    pub dx_end: Option<f64>,
    /// The cells' orientation at release.
    pub orientation: Orientation,
    /// Release phases per table entry.
    pub phases: u32,
    /// The cell–cell passes' continuation budget (0: none).
    pub settle_time: f64,
    /// The pp passes' roughness height (`None`: smooth).
    pub roughness: Option<f64>,
}

impl StudyGrid {
    /// The documented default grid of a channel of height `lz`: one lift from z0 = 2 to t* = 60;
    /// starts z0 = 2, 3, … up to L_z/2 − 1/2; δy = 0, 1, 2; δz = 0.5, 1, …, 3; δx = 8.
    ///
    /// The lift stops at t* = 60 because the power law of seed eq. 12 holds only away from the
    /// centerline: at L_z = 12 the cell reaches z ≈ 3.3 by then, the draft and standard rises agree
    /// within 5 %, and the fits are (ξ, α) = (0.058, 0.99) on standard and between (0.055, 0.96) and
    /// (0.064, 1.09) on draft (windows z ≤ 3 and 3.5), against the seed's (0.069, 1.3); a fit over
    /// the whole run to the centerline gives (0.019, 0.15) (docs/lift.md).
    pub fn defaults(lz: f64) -> Self {
        let top = (0.5 * lz - 0.5).floor().max(2.0) as usize;
        StudyGrid {
            lift_z0: vec![2.0],
            t_star_max: Some(60.0),
            z0: (2..=top).map(|k| k as f64).collect(),
            dy: vec![0.0, 1.0, 2.0],
            dz: (1..=6).map(|k| 0.5 * k as f64).collect(),
            dx: hemoflux_jobs::spec::DEFAULT_DX,
            dx_end: None,
            orientation: Orientation::default(),
            phases: hemoflux_jobs::spec::DEFAULT_PHASES,
            settle_time: 0.0,
            roughness: None,
        }
    }
}

/// A table's `z` axis for collisions started at `z0`: 0.5 to the highest start in steps of 0.5.
pub fn table_z(z0: &[f64]) -> Vec<f64> {
    let top = z0.iter().copied().fold(0.5, f64::max);
    let n = (top / 0.5 + 1e-9).floor() as usize;
    (1..=n.max(1)).map(|k| 0.5 * k as f64).collect()
}

/// The sorted distinct values of `v` (within 1e-9 relative).
fn distinct(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs().max(1.0));
    v
}

/// A Δ table from whatever collisions are stored (`GET /v1/tables/{pair}`): the axes are the distinct
/// separations of the results, `z` [`table_z`] of their starts. For the theory's cp table pass the cp
/// results as `rows` and the pc results as `near_wall_rows` (module documentation).
///
/// # Errors
/// No results, or a result without the numbers the table needs.
pub fn cached_table(
    lz: f64,
    rows: &[ResultRow],
    near_wall_rows: Option<&[ResultRow]>,
) -> Result<hemoflux_core::theory::table::DeltaTable, String> {
    regridded(lz, rows, near_wall_rows, |e| e.delta)
}

/// The standard deviations of [`cached_table`]'s entries on its axes, regridded by the same rule:
/// of each entry, √(standard error² + late change²) for each body — the release phases' scatter
/// about their mean and the mean's change over the second half of the separation, taken as one
/// standard deviation of how far the entry is from settled.
///
/// # Errors
/// As [`cached_table`].
pub fn cached_sigmas(
    lz: f64,
    rows: &[ResultRow],
    near_wall_rows: Option<&[ResultRow]>,
    tier: Option<&TierError>,
) -> Result<EntrySigmas, String> {
    let t = regridded(lz, rows, near_wall_rows, |e| {
        let extra = match tier {
            Some(t) if tier_rank(&e.fidelity) < tier_rank(&t.top) => t.rms,
            _ => [0.0; 2],
        };
        [0, 1].map(|k| e.standard_error[k].hypot(e.late_change[k]).hypot(extra[k]))
    })?;
    Ok(EntrySigmas {
        near_center: t.near_center,
        near_wall: t.near_wall,
    })
}

/// The tier error measured where an input ran at two tiers: over the inputs whose highest tier
/// is `top` and that also ran one tier below it, the root mean square of the difference of each
/// body's |Δ| (means over the phases) between the two. An entry below `top` takes it as one
/// more standard deviation, in quadrature (docs/api.md "Adaptive studies"). For cell–cell entries
/// below standard it is pooled with [`DRAFT_CC_TIER_PRIOR`] ([`cc_tier_error`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TierError {
    /// The tier the error is measured against: entries below it carry it.
    pub top: String,
    /// The root mean square difference, near-center and near-wall body, in a.
    pub rms: [f64; 2],
    /// The study's inputs it was measured on.
    pub pairs: usize,
    /// The entries of [`DRAFT_CC_TIER_PRIOR`] pooled with them (0 where it is not).
    pub prior_pairs: usize,
}

/// The draft tier's error against the standard tier on settled cell–cell entries, in a (near-center
/// body, near-wall body): the root mean square difference of |Δ| between the two tiers over the δz
/// series at z0 = 4.5, δy = 0, δz = 1.5, 2, 2.5, 3 (L_z = 12, Ca = 1, δx = 8, δx_end = 14,
/// `settle_time` 110, numerics revision 3), the one place where whole settled passes ran on both
/// tiers before any study promoted an entry (`data/collisions/lz12-ca1-draft-continued-numerics3/`
/// and `…-standard-continued-numerics3/`, docs/collision.md "Continuing a pass"; the test
/// `the_draft_tier_prior_is_the_shipped_series_rms` recomputes it from those files). Without it a
/// draft study's σ holds only how far each entry is from settled, which says nothing of its tier
/// (docs/theory.md "Error bars": one promoted entry moved ten of its σ).
pub const DRAFT_CC_TIER_PRIOR: [f64; 2] = [0.011_066, 0.021_566];

/// The entries [`DRAFT_CC_TIER_PRIOR`] was measured on.
pub const DRAFT_CC_TIER_PRIOR_PAIRS: usize = 4;

/// The tier error of the cell–cell entries: where a study's inputs ran at draft and standard (its
/// `measured`, [`tier_error`]), pooled with [`DRAFT_CC_TIER_PRIOR`] as the mean square over both
/// sets of pairs; where none did, the prior alone, against standard. Measured against the fine
/// tier, it is left as measured (the prior is draft against standard).
pub fn cc_tier_error(measured: Option<TierError>) -> TierError {
    let prior = DRAFT_CC_TIER_PRIOR_PAIRS;
    match measured {
        Some(t) if t.top != "standard" => t,
        Some(t) => {
            let n = (t.pairs + prior) as f64;
            let rms = [0, 1].map(|k| {
                ((t.pairs as f64 * t.rms[k].powi(2)
                    + prior as f64 * DRAFT_CC_TIER_PRIOR[k].powi(2))
                    / n)
                    .sqrt()
            });
            TierError {
                rms,
                prior_pairs: prior,
                ..t
            }
        }
        None => TierError {
            top: "standard".into(),
            rms: DRAFT_CC_TIER_PRIOR,
            pairs: 0,
            prior_pairs: prior,
        },
    }
}

/// The tier error a study's `roles` carry ([`tier_error`] over every tier of their rows; for the
/// cell–cell role pooled with the prior, [`cc_tier_error`]). `None` for a trace's roles where none
/// of their inputs ran at two tiers: no tier error is known for them.
///
/// # Errors
/// A row lacks a number.
pub fn role_tier_error(
    results: &[(String, Vec<ResultRow>)],
    roles: &[&str],
) -> Result<Option<TierError>, String> {
    let every: Vec<ResultRow> = results
        .iter()
        .filter(|(r, _)| roles.contains(&r.as_str()))
        .flat_map(|(_, rows)| rows.iter().filter(|r| r.output.is_some()).cloned())
        .collect();
    let measured = tier_error(&every)?;
    Ok(if roles == ["cc"] {
        Some(cc_tier_error(measured))
    } else {
        measured
    })
}

/// The order of the tiers: draft 0, standard 1, fine 2.
pub fn tier_rank(fidelity: &str) -> i32 {
    match fidelity {
        "fine" => 2,
        "standard" => 1,
        _ => 0,
    }
}

/// [`TierError`] of a collision role's rows (every tier of them), or `None` where no input ran at
/// two tiers.
pub fn tier_error(rows: &[ResultRow]) -> Result<Option<TierError>, String> {
    let all = entries(rows)?;
    let top = all.iter().map(|e| tier_rank(&e.fidelity)).max();
    let Some(top) = top.filter(|&t| t > 0) else {
        return Ok(None);
    };
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    let mut sum = [0.0; 2];
    let mut pairs = 0;
    for hi in all.iter().filter(|e| tier_rank(&e.fidelity) == top) {
        let below = all.iter().find(|lo| {
            tier_rank(&lo.fidelity) == top - 1
                && same(lo.z0, hi.z0)
                && same(lo.dy, hi.dy)
                && same(lo.dz, hi.dz)
        });
        if let Some(lo) = below {
            for (k, s) in sum.iter_mut().enumerate() {
                *s += (hi.delta[k].abs() - lo.delta[k].abs()).powi(2);
            }
            pairs += 1;
        }
    }
    if pairs == 0 {
        return Ok(None);
    }
    let name = ["draft", "standard", "fine"][top as usize].to_string();
    Ok(Some(TierError {
        top: name,
        rms: sum.map(|s| (s / pairs as f64).sqrt()),
        pairs,
        prior_pairs: 0,
    }))
}

/// The table of `value` of each entry ([`entries`]), regridded onto the axes of the results.
pub(crate) fn regridded(
    lz: f64,
    rows: &[ResultRow],
    near_wall_rows: Option<&[ResultRow]>,
    value: impl Fn(&Entry) -> [f64; 2],
) -> Result<hemoflux_core::theory::table::DeltaTable, String> {
    let outcomes_of = |rows: &[ResultRow]| -> Result<Vec<PairOutcome>, String> {
        Ok(entries(rows)?
            .into_iter()
            .map(|e| {
                let v = value(&e);
                PairOutcome {
                    dy: e.dy,
                    dz: e.dz,
                    z_final_near_center: e.z_final[0],
                    z_final_near_wall: e.z_final[1],
                    delta_near_center: v[0],
                    delta_near_wall: v[1],
                }
            })
            .collect())
    };
    let center = outcomes_of(rows)?;
    let wall = near_wall_rows.map(outcomes_of).transpose()?;
    if center.is_empty() || wall.as_ref().is_some_and(Vec::is_empty) {
        return Err("no results".into());
    }
    let all = || center.iter().chain(wall.iter().flatten());
    let dy = distinct(all().map(|o| o.dy).collect());
    let dz = distinct(all().map(|o| o.dz).collect());
    let starts: Vec<f64> = rows
        .iter()
        .chain(near_wall_rows.unwrap_or_default())
        .filter_map(|r| r.spec.get("z0").and_then(Value::as_f64))
        .collect();
    let z = table_z(&starts);
    let near_center = regrid(lz, &z, &dy, &dz, &center);
    Ok(match wall {
        Some(wall) => hemoflux_core::theory::table::DeltaTable {
            near_wall: regrid(lz, &z, &dy, &dz, &wall).near_wall,
            ..near_center
        },
        None => near_center,
    })
}

/// What a validated study submits.
#[derive(Debug, Clone)]
pub struct StudyPlan {
    /// The grid in use.
    pub grid: StudyGrid,
    /// (role, sweep, its jobs), lift first.
    pub sweeps: Vec<(&'static str, SweepRequest, Vec<JobSpec>)>,
}

/// A collision sweep's refusal as the study's field: the sweep was built for the grid's `k`-th
/// start and its `j`-th δz (or all of them), with the grid's δy.
fn grid_field(e: FieldError, k: usize, j: usize) -> FieldError {
    let field = match e.field.as_str() {
        f if f.starts_with("dz") => format!("grid.dz[{j}]"),
        f if f.starts_with("z0") => format!("grid.z0[{k}]"),
        f if f.starts_with("ca") => "ca".to_string(),
        "lz" => "lz".to_string(),
        "sphere_diameter_um" => "trace.diameter_um".to_string(),
        other => format!("grid.{other}"),
    };
    FieldError::new(field, e.reason)
}

impl StudyRequest {
    /// Parses a request body, naming a bad field by its path.
    pub fn from_json(body: &[u8]) -> Result<Self, FieldError> {
        let v: Value = hemoflux_jobs::body::object(body)?;
        serde_path_to_error::deserialize(v).map_err(FieldError::from_path_error)
    }

    /// Validates every field and plans the sweeps.
    pub fn plan(&self) -> Result<StudyPlan, FieldError> {
        self.check_scalars()?;
        let grid = self.resolved_grid()?;
        let lift = SweepRequest::Lift(LiftSweep {
            lz: self.lz,
            ca: Axis::List(vec![self.ca]),
            z0: Axis::List(grid.lift_z0.clone()),
            fidelity: self.fidelity,
            t_star_max: grid.t_star_max,
            orientation: grid.orientation,
            name: None,
            priority: self.priority,
        });
        let lift_jobs = lift.expand().map_err(|e| {
            let field = e.field.replace("z0", "lift_z0");
            let field = match field.as_str() {
                "ca[0]" => "ca".to_string(),
                "lz" => field,
                other => format!("grid.{other}"),
            };
            FieldError::new(field, e.reason)
        })?;
        let mut sweeps = vec![("lift", lift, lift_jobs)];
        let pairs: &[(&'static str, Pair)] = match self.trace {
            Some(TraceSpecies::Platelet) => &[
                ("cc", Pair::Cc),
                ("cp", Pair::Cp),
                ("pc", Pair::Pc),
                ("pp", Pair::Pp),
            ],
            Some(TraceSpecies::Sphere { .. }) => {
                &[("cc", Pair::Cc), ("cs", Pair::Cs), ("sc", Pair::Sc)]
            }
            None => &[("cc", Pair::Cc)],
        };
        // The cap on every combination, before any is probed.
        let combinations = grid.lift_z0.len()
            + pairs.len() * grid.z0.len() * grid.dy.len() * grid.dz.len() * grid.phases as usize;
        if combinations > hemoflux_jobs::spec::MAX_SWEEP_JOBS {
            return Err(FieldError::new(
                "grid",
                format!(
                    "expands to {combinations} combinations, more than the cap of {} jobs",
                    hemoflux_jobs::spec::MAX_SWEEP_JOBS
                ),
            ));
        }
        for &(role, pair) in pairs {
            let (request, jobs) = self.pair_sweep(role, pair, &grid)?;
            sweeps.push((role, request, jobs));
        }
        Ok(StudyPlan { grid, sweeps })
    }

    /// The draws of the study's solve: its `uncertainty`, or with a target and none stated
    /// [`adaptive::DEFAULT_DRAWS`] from seed 1 (a target is an interval's width).
    pub fn draws(&self) -> Option<StudyUncertainty> {
        self.uncertainty
            .or(self.target.as_ref().map(|_| StudyUncertainty {
                draws: adaptive::DEFAULT_DRAWS,
                seed: default_seed(),
            }))
    }

    /// L_z, Ca, D̄, the hematocrits and the trace sphere's size.
    fn check_scalars(&self) -> Result<(), FieldError> {
        hemoflux_jobs::spec::check_name("name", self.name.as_deref())?;
        for (field, v) in [("lz", self.lz), ("ca", self.ca)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(FieldError::new(
                    field,
                    format!("must be a finite number > 0, got {v}"),
                ));
            }
        }
        if !(self.d_bar.is_finite() && self.d_bar >= 0.0) {
            return Err(FieldError::new(
                "d_bar",
                format!("must be a finite number ≥ 0, got {}", self.d_bar),
            ));
        }
        if let Some(u) = &self.uncertainty {
            if let Err(TheoryError::InvalidInput { field, reason }) =
                u.request().validate("uncertainty.draws")
            {
                return Err(FieldError::new(field, reason));
            }
        }
        if let Some(t) = &self.target {
            t.validate()?;
        }
        if self.ht.is_empty() {
            return Err(FieldError::new("ht", "must not be empty"));
        }
        for (k, &h) in self.ht.iter().enumerate() {
            hemoflux_core::theory::input::validate_ht(h)
                .map_err(|e| FieldError::new(format!("ht[{k}]"), e.to_string()))?;
        }
        if self.ht.len() > 16 {
            return Err(FieldError::new("ht", "at most 16 hematocrits"));
        }
        if let Some(TraceSpecies::Sphere { diameter_um }) = self.trace {
            // The collision scene's range of sphere sizes.
            let (r_min, r_max) = hemoflux_core::scene::collision::SPHERE_RADIUS_RANGE;
            let a = hemoflux_core::theory::input::defaults::A_UM;
            let (d_min, d_max) = (2.0 * r_min * a, 2.0 * r_max * a);
            if !(diameter_um.is_finite() && (d_min..=d_max).contains(&diameter_um)) {
                return Err(FieldError::new(
                    "trace.diameter_um",
                    format!(
                        "must lie in [{d_min:.3}, {d_max:.3}] µm (the spheres the cell–sphere scene resolves), got {diameter_um}"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The grid with the defaults for L_z where it says nothing, checked as table axes.
    fn resolved_grid(&self) -> Result<StudyGrid, FieldError> {
        let d = StudyGrid::defaults(self.lz);
        let g = &self.grid;
        let axis = |a: &Option<Axis>, field: &str, default: &Vec<f64>| match a {
            Some(a) => a.values(&format!("grid.{field}")),
            None => Ok(default.clone()),
        };
        let grid = StudyGrid {
            lift_z0: axis(&g.lift_z0, "lift_z0", &d.lift_z0)?,
            t_star_max: g.t_star_max.or(d.t_star_max),
            z0: axis(&g.z0, "z0", &d.z0)?,
            dy: axis(&g.dy, "dy", &d.dy)?,
            dz: axis(&g.dz, "dz", &d.dz)?,
            dx: g.dx.unwrap_or(d.dx),
            dx_end: g.dx_end.or(d.dx_end),
            orientation: g.orientation.unwrap_or(d.orientation),
            phases: g.phases.unwrap_or(d.phases),
            settle_time: g.settle_time.unwrap_or(d.settle_time),
            roughness: g.roughness.or(d.roughness),
        };
        let most = hemoflux_core::scene::collision::MAX_ROUGHNESS;
        if let Some(r) = grid
            .roughness
            .filter(|r| !(r.is_finite() && *r > 0.0 && *r <= most))
        {
            return Err(FieldError::new(
                "grid.roughness",
                format!("must lie in (0, {most}] a, got {r}"),
            ));
        }
        let max = hemoflux_core::scene::collision::MAX_PHASES;
        if !(1..=max).contains(&grid.phases) {
            return Err(FieldError::new(
                "grid.phases",
                format!("must lie in [1, {max}], got {}", grid.phases),
            ));
        }
        for (field, axis) in [("dy", &grid.dy), ("dz", &grid.dz)] {
            if let Some(k) = axis.iter().position(|&v| v < 0.0) {
                return Err(FieldError::new(
                    format!("grid.{field}[{k}]"),
                    "must be ≥ 0 (the table's separations)",
                ));
            }
            if axis.windows(2).any(|w| w[1] <= w[0]) {
                return Err(FieldError::new(
                    format!("grid.{field}"),
                    "must be strictly increasing (a table axis)",
                ));
            }
        }
        for (field, axis) in [("z0", &grid.z0), ("lift_z0", &grid.lift_z0)] {
            if axis.windows(2).any(|w| w[1] <= w[0]) {
                return Err(FieldError::new(
                    format!("grid.{field}"),
                    "must be strictly increasing",
                ));
            }
        }
        Ok(grid)
    }

    /// The sweep of one pair (`role` in the study): its jobs at every start of the grid the scene
    /// runs, δz by δz; starts the pair does not run (a body in or too near a wall, bodies that barely
    /// pass) are left out, and if none is left the study is refused naming the first reason.
    fn pair_sweep(
        &self,
        role: &str,
        pair: Pair,
        grid: &StudyGrid,
    ) -> Result<(SweepRequest, Vec<JobSpec>), FieldError> {
        let mut jobs = Vec::new();
        let mut starts: Vec<f64> = Vec::new();
        let mut kept_dz: Vec<f64> = Vec::new();
        let mut first_refusal: Option<FieldError> = None;
        for (k, &z0) in grid.z0.iter().enumerate() {
            // Each δz on its own: its jobs (one per δy) or why the scene refuses it.
            let mut kept = Vec::new();
            let mut by_dz: Vec<Vec<JobSpec>> = Vec::new();
            for (j, &dz) in grid.dz.iter().enumerate() {
                match self.collision_sweep(pair, grid, z0, vec![dz]).expand() {
                    Ok(per_dy) => {
                        kept.push(dz);
                        by_dz.push(per_dy);
                    }
                    // A body in or too near a wall, or bodies that barely pass: this pair
                    // does not run the start (module documentation).
                    Err(e) if e.kind == RefusalKind::StartNotRun => {
                        first_refusal.get_or_insert(e);
                    }
                    Err(e) => return Err(grid_field(e, k, j)),
                }
            }
            if kept.is_empty() {
                continue;
            }
            // In the order the start's sweep would expand them: δy outer, δz, then phases.
            let n = grid.phases as usize;
            for y in 0..grid.dy.len() {
                jobs.extend(
                    by_dz
                        .iter()
                        .flat_map(|per_dy| per_dy[y * n..(y + 1) * n].to_vec()),
                );
            }
            starts.push(z0);
            kept_dz.extend(kept);
        }
        if jobs.is_empty() {
            let why =
                first_refusal.map_or_else(String::new, |e| format!(": {}: {}", e.field, e.reason));
            return Err(FieldError::new(
                "grid",
                format!("no start of the grid is valid for the {role} pair{why}"),
            ));
        }
        // One sweep per pair: its axes span the starts kept, its jobs are the valid combinations.
        kept_dz.sort_by(f64::total_cmp);
        kept_dz.dedup();
        let request = SweepRequest::Collision(CollisionSweep {
            z0: Axis::List(starts),
            ..self.collision_fields(pair, grid, grid.z0[0], kept_dz)
        });
        Ok((request, jobs))
    }

    fn collision_sweep(&self, pair: Pair, grid: &StudyGrid, z0: f64, dz: Vec<f64>) -> SweepRequest {
        SweepRequest::Collision(self.collision_fields(pair, grid, z0, dz))
    }

    fn collision_fields(
        &self,
        pair: Pair,
        grid: &StudyGrid,
        z0: f64,
        dz: Vec<f64>,
    ) -> CollisionSweep {
        CollisionSweep {
            pair,
            lz: self.lz,
            ca: Axis::List(vec![self.ca]),
            z0: Axis::List(vec![z0]),
            dy: Axis::List(grid.dy.clone()),
            dz: Axis::List(dz),
            dx: grid.dx,
            dx_end: grid.dx_end,
            sphere_diameter_um: match (pair, &self.trace) {
                (Pair::Cs | Pair::Sc, Some(TraceSpecies::Sphere { diameter_um })) => {
                    Some(*diameter_um)
                }
                _ => None,
            },
            fidelity: self.fidelity,
            orientation: grid.orientation,
            phases: grid.phases,
            settle_time: (pair == Pair::Cc).then_some(grid.settle_time),
            roughness: grid.roughness.filter(|_| pair == Pair::Pp),
            name: None,
            priority: self.priority,
        }
    }
}

/// The lift law a study uses: the fit of its lowest lift run that produced one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LiftLaw {
    /// ξ of seed eq. 12.
    pub xi: f64,
    /// α.
    pub alpha: f64,
    /// The release height of the run it comes from.
    pub z0: f64,
    /// The covariance of (ln ξ, α) over fit windows of that run's trajectory
    /// ([`hemoflux_core::scene::lift::window_covariance`]); `None` when the result holds too few
    /// samples for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<[[f64; 2]; 2]>,
}

/// The window covariance of a lift result's trajectory: its samples (t*, z) after the release
/// transient, as the run's own fit takes them.
fn lift_covariance(output: &Value) -> Option<[[f64; 2]; 2]> {
    use hemoflux_core::scene::lift::{window_covariance, FIT_SKIP_T_STAR};
    let points: Vec<(f64, f64)> = output
        .get("trajectory")?
        .as_array()?
        .iter()
        .filter_map(|s| Some((s.get("t_star")?.as_f64()?, s.get("z")?.as_f64()?)))
        .filter(|&(t, _)| t >= FIT_SKIP_T_STAR)
        .collect();
    window_covariance(&points).map(|w| w.covariance)
}

fn number(v: &Value, key: &str, what: &str) -> Result<f64, String> {
    v.get(key)
        .and_then(Value::as_f64)
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("{what}: no finite `{key}`"))
}

/// What a study's `uncertainty` section states, in its own words.
pub const UNCERTAINTY_SOURCE: &str = "lift_covariance: the spread of (ln ξ, α) over the fit windows of the lift run whose α > 0 (of ten) plus the whole fit's formal covariance; tables: each entry's √(standard error over its release phases² + late change²), regridded as the entries are; each role's tier error as noted after this (for cc always: the draft tier's against standard; for a trace's roles only where their entries ran at two tiers)";

/// How a role's tier error was obtained, for the input's `uncertainty.source`.
fn tier_note(role: &str, t: &TierError) -> String {
    let rms = format!(
        "rms {:.4} a near the center, {:.4} a near the wall",
        t.rms[0], t.rms[1]
    );
    let top = &t.top;
    match (t.pairs, t.prior_pairs) {
        (0, p) => format!(
            "{role}: the draft tier's error against standard ({rms}, over the {p} settled entries of studies::DRAFT_CC_TIER_PRIOR), added to every entry below {top}"
        ),
        (n, 0) => format!(
            "{role}: the tier error, measured on {n} entries that ran at {top} and below ({rms}), added to every entry below {top}"
        ),
        (n, p) => format!(
            "{role}: the tier error, measured on {n} entries that ran at {top} and below and pooled with the {p} of studies::DRAFT_CC_TIER_PRIOR ({rms}), added to every entry below {top}"
        ),
    }
}

/// The lift law from the lift sweep's results.
///
/// # Errors
/// No run produced a fit.
pub fn lift_law(rows: &[ResultRow]) -> Result<LiftLaw, String> {
    let mut best: Option<LiftLaw> = None;
    for r in rows {
        let Some(out) = &r.output else { continue };
        let (Some(xi), Some(alpha)) = (
            out.get("xi").and_then(Value::as_f64),
            out.get("alpha").and_then(Value::as_f64),
        ) else {
            continue;
        };
        let z0 = number(&r.spec, "z0", &format!("lift job {}", r.job_id))?;
        if xi.is_finite() && alpha.is_finite() && best.is_none_or(|b| z0 < b.z0) {
            best = Some(LiftLaw {
                xi,
                alpha,
                z0,
                covariance: lift_covariance(out),
            });
        }
    }
    best.ok_or_else(|| "lift: no lift run produced a fit of seed eq. 12".to_string())
}

/// One table entry: the passes of one start and separation, over the release phases stored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    /// The near-center body's start.
    pub z0: f64,
    /// The separations at the start.
    pub dy: f64,
    /// The start's height offset.
    pub dz: f64,
    /// The phases averaged (their indices).
    pub phases: Vec<u32>,
    /// The mean over them of each body's Δ (near-center, near-wall), signed, in a.
    pub delta: [f64; 2],
    /// The sample standard deviation of each body's Δ over the phases (0 with one phase).
    pub spread: [f64; 2],
    /// The standard error of the mean, spread/√n.
    pub standard_error: [f64; 2],
    /// The late change of the mean Δ of each body: the mean of the phases' signed
    /// `delta_change_late` (the mean's change over the second half of the separation).
    pub late_change: [f64; 2],
    /// The largest |late change| of each body's Δ over the phases.
    pub largest_late_change: [f64; 2],
    /// The mean final heights.
    pub z_final: [f64; 2],
    /// The tier of its passes (the spec's `fidelity`; an entry's passes share it).
    pub fidelity: String,
}

/// The entries of a collision sweep's results: the rows whose specs agree but for `phase` are one
/// entry, its Δ their mean ([`Entry`]), in the order of each entry's first row.
///
/// # Errors
/// A result without the numbers the table needs.
pub fn entries(rows: &[ResultRow]) -> Result<Vec<Entry>, String> {
    // Each entry's rows: (z0, dy, dz), phase, Δ, late change, final heights.
    type Pass = (u32, [f64; 2], [f64; 2], [f64; 2]);
    let mut groups: Vec<([f64; 3], String, Vec<Pass>)> = Vec::new();
    let mut index: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for r in rows {
        let Some(out) = &r.output else { continue };
        let what = format!("collision job {}", r.job_id);
        let mut key = r.spec.clone();
        if let Some(o) = key.as_object_mut() {
            o.remove("phase");
        }
        let key = key.to_string();
        let phase = r.spec.get("phase").and_then(Value::as_u64).unwrap_or(0) as u32;
        let late = out
            .get("delta_change_late")
            .and_then(Value::as_array)
            .map(|a| [0, 1].map(|k| a.get(k).and_then(Value::as_f64).unwrap_or(0.0)))
            .unwrap_or([0.0; 2]);
        let pass = (
            phase,
            [
                number(out, "delta_near_center", &what)?,
                number(out, "delta_near_wall", &what)?,
            ],
            late,
            [
                number(out, "z_final_near_center", &what)?,
                number(out, "z_final_near_wall", &what)?,
            ],
        );
        match index.get(&key) {
            Some(&g) => groups[g].2.push(pass),
            None => {
                let start = [
                    number(&r.spec, "z0", &what)?,
                    number(&r.spec, "dy", &what)?,
                    number(&r.spec, "dz", &what)?,
                ];
                let fidelity = r.spec["fidelity"].as_str().unwrap_or("draft").to_string();
                index.insert(key, groups.len());
                groups.push((start, fidelity, vec![pass]));
            }
        }
    }
    Ok(groups
        .into_iter()
        .map(|([z0, dy, dz], fidelity, mut passes)| {
            passes.sort_by_key(|p| p.0);
            let n = passes.len() as f64;
            let mean = |f: &dyn Fn(&Pass) -> f64| passes.iter().map(f).sum::<f64>() / n;
            let delta = [0, 1].map(|k| mean(&|p| p.1[k]));
            let spread = [0, 1].map(|k| {
                if passes.len() < 2 {
                    0.0
                } else {
                    let ss: f64 = passes.iter().map(|p| (p.1[k] - delta[k]).powi(2)).sum();
                    (ss / (n - 1.0)).sqrt()
                }
            });
            Entry {
                z0,
                dy,
                dz,
                phases: passes.iter().map(|p| p.0).collect(),
                delta,
                spread,
                standard_error: spread.map(|s| s / n.sqrt()),
                late_change: [0, 1].map(|k| mean(&|p| p.2[k])),
                largest_late_change: [0, 1]
                    .map(|k| passes.iter().map(|p| p.2[k].abs()).fold(0.0, f64::max)),
                z_final: [0, 1].map(|k| mean(&|p| p.3[k])),
                fidelity,
            }
        })
        .collect())
}

/// The rows of `rows` that a study's assembly takes: of every input (the rows whose specs agree but
/// for `fidelity` and `phase`), the done rows of the highest tier that ran. A study that runs one
/// tier keeps every done row; an adaptive study's promoted entry replaces its lower tier's rows.
pub fn top_tier(rows: Vec<ResultRow>) -> Vec<ResultRow> {
    let rank = |r: &ResultRow| tier_rank(r.spec["fidelity"].as_str().unwrap_or("draft"));
    let key = |r: &ResultRow| {
        let mut k = r.spec.clone();
        if let Some(o) = k.as_object_mut() {
            o.remove("fidelity");
            o.remove("phase");
        }
        k.to_string()
    };
    let mut best: std::collections::HashMap<String, i32> = std::collections::HashMap::new();
    for r in rows.iter().filter(|r| r.output.is_some()) {
        let b = best.entry(key(r)).or_insert(rank(r));
        *b = (*b).max(rank(r));
    }
    rows.into_iter()
        .filter(|r| r.output.is_some() && best.get(&key(r)) == Some(&rank(r)))
        .collect()
}

/// The rows of one role of a study's results that its assembly takes ([`top_tier`]).
pub fn role_rows(results: &[(String, Vec<ResultRow>)], role: &str) -> Vec<ResultRow> {
    top_tier(
        results
            .iter()
            .filter(|(r, _)| r == role)
            .flat_map(|(_, rows)| rows.iter().cloned())
            .collect(),
    )
}

/// The theory input of a study from its results, by role (module documentation).
///
/// # Errors
/// A role's results are missing or lack a number.
pub fn assemble(
    request: &StudyRequest,
    results: &[(String, Vec<ResultRow>)],
) -> Result<(Value, LiftLaw), String> {
    let of = |role: &str| role_rows(results, role);
    let lift = lift_law(&of("lift"))?;
    let table = |role: &str| -> Result<Value, String> {
        Ok(json!(
            cached_table(request.lz, &of(role), None).map_err(|e| format!("{role}: {e}"))?
        ))
    };
    let tier_notes = std::cell::RefCell::new(Vec::<String>::new());
    let sigmas = |center: &str, wall: Option<&str>| -> Result<Value, String> {
        let wall_rows = wall.map(of);
        let roles: Vec<&str> = std::iter::once(center).chain(wall).collect();
        let tier = role_tier_error(results, &roles).map_err(|e| format!("{center}: {e}"))?;
        if let Some(t) = &tier {
            tier_notes.borrow_mut().push(tier_note(center, t));
        }
        Ok(json!(cached_sigmas(
            request.lz,
            &of(center),
            wall_rows.as_deref(),
            tier.as_ref(),
        )
        .map_err(|e| format!("{center}: {e}"))?))
    };
    let mut tables = serde_json::Map::new();
    let mut table_sigmas = serde_json::Map::new();
    tables.insert("cc".into(), table("cc")?);
    table_sigmas.insert("cc".into(), sigmas("cc", None)?);
    // The trace's table: its displacement near the center from one sweep, near the wall from the
    // reverse one.
    let combined = |center: &str, wall: &str| -> Result<Value, String> {
        Ok(json!(cached_table(
            request.lz,
            &of(center),
            Some(&of(wall))
        )
        .map_err(|e| format!("{center} and {wall}: {e}"))?))
    };
    let mut trace = Value::Null;
    match request.trace {
        Some(TraceSpecies::Platelet) => {
            tables.insert("cp".into(), combined("cp", "pc")?);
            tables.insert("pp".into(), table("pp")?);
            table_sigmas.insert("cp".into(), sigmas("cp", Some("pc"))?);
            table_sigmas.insert("pp".into(), sigmas("pp", None)?);
            trace = json!({ "species": "platelet" });
        }
        Some(TraceSpecies::Sphere { diameter_um }) => {
            tables.insert("cp".into(), combined("cs", "sc")?);
            table_sigmas.insert("cp".into(), sigmas("cs", Some("sc"))?);
            trace = json!({ "species": "sphere", "diameter_um": diameter_um });
        }
        None => {}
    }
    let mut input = json!({
        "lz": request.lz,
        "flow": "poiseuille",
        "lift": { "kind": "power_law", "xi": lift.xi, "alpha": lift.alpha },
        "tables": tables,
        "ht": request.ht[0],
        "d_bar": request.d_bar,
        "element_size": ELEMENT_SIZE,
        "integration_step": ELEMENT_SIZE,
        "physics": { "ca": request.ca },
    });
    if !trace.is_null() {
        input["trace"] = trace;
    }
    let notes = tier_notes.into_inner();
    let source = if notes.is_empty() {
        UNCERTAINTY_SOURCE.to_string()
    } else {
        format!("{UNCERTAINTY_SOURCE}; {}", notes.join("; "))
    };
    let mut uncertainty = json!({
        "tables": table_sigmas,
        "source": source,
    });
    if let Some(c) = lift.covariance {
        uncertainty["lift_covariance"] = json!(c);
    }
    input["uncertainty"] = uncertainty;
    Ok((input, lift))
}

/// Solves the profiles of `input` at each hematocrit: `{ summaries, failed, curves, assembly_seconds }`,
/// `failed` listing `{ ht, error }` for each hematocrit that did not solve.
///
/// # Errors
/// The input is refused, or no hematocrit solves (each one's typed cause as text).
pub fn solve(input: &Value, hts: &[f64], draws: Option<StudyUncertainty>) -> Result<Value, String> {
    let start = std::time::Instant::now();
    let theory = TheoryInput::from_json(&input.to_string()).map_err(|e| e.to_string())?;
    theory.validate().map_err(|e| e.to_string())?;
    let prepared = PreparedTheory::new(&theory).map_err(|e| e.to_string())?;
    let assembly_seconds = start.elapsed().as_secs_f64();
    // Each hematocrit on its own: the profiles that solve are kept, the others named in `failed`; the
    // solve fails only when none does.
    let mut predictions = Vec::with_capacity(hts.len());
    let mut failed = Vec::new();
    for &ht in hts {
        match prepared.predict(ht, theory.d_bar) {
            Ok(p) => predictions.push(p),
            Err(e) => failed.push(json!({ "ht": ht, "error": e.to_string() })),
        }
    }
    if predictions.is_empty() {
        return Err(failed
            .iter()
            .map(|f| format!("Ht {}: {}", f["ht"], f["error"].as_str().unwrap_or("")))
            .collect::<Vec<_>>()
            .join("; "));
    }
    let mut summaries: Vec<Value> = predictions
        .iter()
        .map(|p| serde_json::to_value(&p.summary).expect("summaries serialize"))
        .collect();
    let bands = match draws {
        None => Vec::new(),
        Some(u) => {
            let request = u.request();
            let solved: Vec<f64> = predictions.iter().map(|p| p.summary.ht).collect();
            let started = std::time::Instant::now();
            let reports = uncertainty::propagate(&theory, &solved, theory.d_bar, &request)
                .map_err(|e| format!("uncertainty: {e}"))?;
            let seconds = started.elapsed().as_secs_f64();
            for (s, r) in summaries.iter_mut().zip(&reports) {
                s["uncertainty"] = profile_output::uncertainty_summary(r, u.seed, seconds);
            }
            reports
        }
    };
    Ok(json!({
        "summaries": summaries,
        "failed": failed,
        "curves": profile_output::curves_with_bands(&prepared, &predictions, &bands),
        "assembly_seconds": assembly_seconds,
        "seconds": start.elapsed().as_secs_f64(),
    }))
}

/// One sweep of a study and its jobs per state.
#[derive(Debug, Clone, Serialize)]
pub struct StudySweep {
    /// lift, cc, cp, pc, pp, cs or sc.
    pub role: String,
    /// The sweep's id.
    pub sweep: i64,
    /// Its jobs.
    pub total: i64,
    /// Its jobs per state.
    pub counts: SweepCounts,
}

/// A study's jobs per state, over all its sweeps, and per sweep.
pub async fn study_counts(
    store: &Store,
    id: i64,
) -> anyhow::Result<(SweepCounts, Vec<StudySweep>)> {
    let mut all = SweepCounts::default();
    let mut per = Vec::new();
    for (role, sweep) in store.study_sweeps(id).await? {
        let c = store.sweep_counts(sweep).await?;
        all.queued += c.queued;
        all.leased += c.leased;
        all.done += c.done;
        all.failed += c.failed;
        all.cancelled += c.cancelled;
        per.push(StudySweep {
            role,
            sweep,
            total: c.total(),
            counts: c,
        });
    }
    Ok((all, per))
}

/// Ends every running study that can end: failed as soon as every job of one role failed for good,
/// cancelled as soon as one was cancelled, solved when all are done or failed (the input assembled
/// from the results, the failed jobs named in `left_out`). Safe to call at any
/// time from anywhere; one call at a time does the work, and a study ends once.
pub async fn advance(store: &Store) -> anyhow::Result<()> {
    let _one_at_a_time = store.study_lock.lock().await;
    for id in store.running_studies().await? {
        if let Some(end) = check(store, id).await? {
            if store.end_study(id, &end).await? {
                tracing::info!(study = id, state = end_name(&end), "study ended");
            }
        }
    }
    Ok(())
}

/// How a running study ends now, if it does. Errors are the store's (the next check retries); a
/// study that cannot be assembled or solved ends failed with the reason instead, so that it does not
/// hold up the others.
async fn check(store: &Store, id: i64) -> anyhow::Result<Option<StudyEnd>> {
    let (counts, sweeps) = study_counts(store, id).await?;
    // A role every job of which failed leaves the theory without that input (the lift law, or a
    // table with no outcome at all): the study fails at once. Other failed jobs are left out of
    // their table (its interpolation between the outcomes that ran fills their point) and named in
    // the answer's `left_out`; the study waits for the rest. A cancelled job ends it at once.
    // (failed, total) per role.
    let mut roles: std::collections::BTreeMap<&str, (i64, i64)> = Default::default();
    for s in &sweeps {
        let r = roles.entry(&s.role).or_default();
        r.0 += s.counts.failed;
        r.1 += s.total;
    }
    let exhausted = roles
        .iter()
        .find(|(_, (failed, total))| *total > 0 && failed == total)
        .map(|(role, _)| role.to_string());
    // A cancelled study whose jobs were all running already has no cancelled job; its sweeps say.
    let cancelled = counts.cancelled > 0 || store.study_cancel_requested(id).await?;
    if counts.queued + counts.leased > 0
        && !cancelled
        && exhausted.is_none()
        && !adaptive::due(store, id, &counts).await?
    {
        return Ok(None);
    }
    let mut results = Vec::with_capacity(sweeps.len());
    for s in sweeps {
        results.push((s.role, store.sweep_results(s.sweep).await?));
    }
    let failures = || {
        results
            .iter()
            .flat_map(|(role, rows)| rows.iter().map(move |r| (role, r)))
            .filter(|(_, r)| r.state == "failed")
    };
    if let Some(role) = exhausted {
        // The first failed job's message (the counts were read first: a retry may have queued it).
        let error = failures().find(|(r, _)| **r == role).map_or_else(
            || format!("every {role} job failed"),
            |(_, row)| {
                format!(
                    "every {role} job failed, so the theory has no {role} input; job {}: {}",
                    row.job_id,
                    row.error.as_deref().unwrap_or("no message")
                )
            },
        );
        return Ok(Some(StudyEnd::Failed { input: None, error }));
    }
    let left_out: Vec<Value> = failures()
        .map(|(role, row)| {
            json!({
                "role": role,
                "job_id": row.job_id,
                "spec": row.spec,
                "error": row.error.as_deref().unwrap_or("no message"),
            })
        })
        .collect();
    if cancelled {
        return Ok(Some(StudyEnd::Cancelled {
            reason: match counts.cancelled {
                0 => "cancelled while its jobs were running".to_string(),
                n => format!("{n} of its jobs were cancelled"),
            },
        }));
    }
    let Some(row) = store.study(id).await? else {
        return Ok(None);
    };
    let request: StudyRequest = match serde_json::from_value(row.request) {
        Ok(r) => r,
        Err(e) => {
            return Ok(Some(StudyEnd::Failed {
                input: None,
                error: format!("the stored request does not read: {e}"),
            }))
        }
    };
    let (input, lift) = match assemble(&request, &results) {
        Ok(v) => v,
        Err(error) => return Ok(Some(StudyEnd::Failed { input: None, error })),
    };
    let (hts, for_solve, draws) = (request.ht.clone(), input.clone(), request.draws());
    let end = match tokio::task::spawn_blocking(move || solve(&for_solve, &hts, draws)).await {
        Ok(Ok(mut profile)) => {
            if let Some(target) = &request.target {
                let next = adaptive::next(store, id, &request, target, &results, &input, &profile);
                match next.await? {
                    adaptive::Next::Continue => return Ok(None),
                    adaptive::Next::Stop(report) => profile["adaptive"] = report,
                }
            }
            profile["lift"] = json!(lift);
            profile["left_out"] = json!(left_out);
            StudyEnd::Done { input, profile }
        }
        Ok(Err(e)) => StudyEnd::Failed {
            input: Some(input),
            error: format!("profile solve: {e}"),
        },
        Err(e) => StudyEnd::Failed {
            input: Some(input),
            error: format!("profile solve: the solver panicked: {e}"),
        },
    };
    Ok(Some(end))
}

fn end_name(end: &StudyEnd) -> &'static str {
    match end {
        StudyEnd::Done { .. } => "done",
        StudyEnd::Failed { .. } => "failed",
        StudyEnd::Cancelled { .. } => "cancelled",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hemoflux_jobs::protocol::Provenance;

    fn request(trace: Option<TraceSpecies>) -> StudyRequest {
        StudyRequest {
            lz: 12.0,
            ca: 1.0,
            fidelity: Fidelity::Draft,
            ht: vec![0.1, 0.2],
            trace,
            grid: GridRequest::default(),
            d_bar: 0.0,
            priority: 0,
            uncertainty: None,
            name: None,
            target: None,
        }
    }

    #[test]
    fn default_grids_follow_the_channel() {
        let g = StudyGrid::defaults(12.0);
        assert_eq!(g.z0, vec![2.0, 3.0, 4.0, 5.0]);
        assert_eq!(g.dy, vec![0.0, 1.0, 2.0]);
        assert_eq!(g.dz, vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
        assert_eq!(
            table_z(&g.z0),
            (1..=10).map(|k| 0.5 * k as f64).collect::<Vec<_>>()
        );
        assert_eq!(
            StudyGrid::defaults(17.73).z0,
            (2..=8).map(f64::from).collect::<Vec<_>>()
        );
    }

    /// Every planned job is one its scene accepts; the starts a pair's scene refuses are left out,
    /// and a platelet study adds the three platelet pairs.
    #[test]
    fn plans_hold_only_valid_starts_and_the_pairs_the_trace_needs() {
        let rbc = request(None).plan().unwrap();
        let roles: Vec<&str> = rbc.sweeps.iter().map(|s| s.0).collect();
        assert_eq!(roles, ["lift", "cc"]);
        let cc = &rbc.sweeps[1].2;
        assert!(!cc.is_empty() && cc.len() < 4 * 3 * 6, "{} jobs", cc.len());
        for job in cc {
            let run = hemoflux_jobs::spec::collision_run(job).expect("a cc job");
            assert!(run.validate().is_ok(), "{job:?}");
        }
        // Start by start, in the order that start's own sweep expands (δy outer, δz inner).
        let mut expected = Vec::new();
        for &z0 in &rbc.grid.z0 {
            let kept = distinct(
                cc.iter()
                    .filter_map(|j| match j {
                        JobSpec::Collision { z0: z, dz, .. } if *z == z0 => Some(*dz),
                        _ => None,
                    })
                    .collect(),
            );
            if !kept.is_empty() {
                let sweep = request(None).collision_sweep(Pair::Cc, &rbc.grid, z0, kept);
                expected.extend(sweep.expand().unwrap());
            }
        }
        assert_eq!(*cc, expected);
        let platelets = request(Some(TraceSpecies::Platelet)).plan().unwrap();
        let roles: Vec<&str> = platelets.sweeps.iter().map(|s| s.0).collect();
        assert_eq!(roles, ["lift", "cc", "cp", "pc", "pp"]);
        // A platelet comes closer to the wall than a cell: more pp starts than cc.
        assert!(platelets.sweeps[4].2.len() > cc.len());
        assert_eq!(platelets.sweeps[1].2, *cc);
        let spheres = request(Some(TraceSpecies::Sphere { diameter_um: 2.0 }))
            .plan()
            .unwrap();
        let roles: Vec<&str> = spheres.sweeps.iter().map(|s| s.0).collect();
        assert_eq!(roles, ["lift", "cc", "cs", "sc"]);
        for job in &spheres.sweeps[2].2 {
            let run = hemoflux_jobs::spec::collision_run(job).expect("a cs job");
            assert!((run.sphere_radius - 1.0 / 2.82).abs() < 1e-12);
            assert!(run.validate().is_ok(), "{job:?}");
        }
    }

    /// `grid.orientation` releases the cells of the lift and of every cell pair so, and only
    /// them; lying flat, a near-wall cell may start lower, so the grid keeps more starts.
    #[test]
    fn a_studys_release_orientation_reaches_every_cell_job() {
        let mut flat = request(Some(TraceSpecies::Platelet));
        flat.grid.orientation = Some(Orientation::WallNormal);
        let flat = flat.plan().unwrap();
        let rolling = request(Some(TraceSpecies::Platelet)).plan().unwrap();
        assert_eq!(flat.grid.orientation, Orientation::WallNormal);
        let released = |job: &JobSpec| match job {
            JobSpec::Lift { orientation, .. } | JobSpec::Collision { orientation, .. } => {
                *orientation
            }
            JobSpec::Probe { .. } => panic!("a probe in a study"),
        };
        for ((role, _, jobs), (_, _, before)) in flat.sweeps.iter().zip(&rolling.sweeps) {
            let expected = match *role {
                "pp" => Orientation::Vorticity,
                _ => Orientation::WallNormal,
            };
            assert!(jobs.iter().all(|j| released(j) == expected), "{role}");
            if *role == "pp" {
                assert_eq!(jobs, before);
            }
        }
        assert!(flat.sweeps[1].2.len() > rolling.sweeps[1].2.len());
    }

    /// `grid.settle_time` continues the cell–cell passes only: every cc job carries it, the
    /// lift and the platelet pairs keep the jobs they had; out of range it is refused naming
    /// `grid.settle_time`.
    #[test]
    fn a_studys_continuation_reaches_the_cell_pairs_only() {
        let mut long = request(Some(TraceSpecies::Platelet));
        long.grid.settle_time = Some(120.0);
        let plan = long.plan().unwrap();
        let plain = request(Some(TraceSpecies::Platelet)).plan().unwrap();
        assert_eq!(plan.grid.settle_time, 120.0);
        for ((role, _, jobs), (_, _, before)) in plan.sweeps.iter().zip(&plain.sweeps) {
            if *role == "cc" {
                assert!(jobs.iter().all(|j| matches!(
                    j,
                    JobSpec::Collision { settle_time: Some(t), .. } if *t == 120.0
                )));
                assert_eq!(jobs.len(), before.len());
            } else {
                assert_eq!(jobs, before, "{role}");
            }
        }
        let mut bad = request(None);
        bad.grid.settle_time = Some(-5.0);
        assert_eq!(bad.plan().unwrap_err().field, "grid.settle_time");
    }

    /// `grid.roughness` makes the platelet–platelet passes rough: every pp job carries it, the
    /// lift and the other pairs keep the jobs they had; out of (0, 0.1] it is refused naming
    /// `grid.roughness`.
    #[test]
    fn a_studys_roughness_reaches_the_platelet_pairs_only() {
        let mut rough = request(Some(TraceSpecies::Platelet));
        rough.grid.roughness = Some(0.02);
        let plan = rough.plan().unwrap();
        let plain = request(Some(TraceSpecies::Platelet)).plan().unwrap();
        let mut seen = false;
        for ((role, _, jobs), (_, _, before)) in plan.sweeps.iter().zip(&plain.sweeps) {
            if *role == "pp" {
                seen = true;
                assert!(jobs.iter().all(|j| matches!(
                    j,
                    JobSpec::Collision { roughness: Some(r), .. } if *r == 0.02
                )));
                assert_eq!(jobs.len(), before.len());
            } else {
                assert_eq!(jobs, before, "{role}");
            }
        }
        assert!(seen);
        for r in [0.0, -0.01, 0.2, f64::NAN] {
            let mut bad = request(Some(TraceSpecies::Platelet));
            bad.grid.roughness = Some(r);
            assert_eq!(bad.plan().unwrap_err().field, "grid.roughness", "{r}");
        }
    }

    /// The demo's study (`hemoflux demo`, README): a lift and the three cc starts its grid allows.
    #[test]
    fn the_demo_study_plans_four_jobs() {
        let demo =
            StudyRequest::from_json(include_bytes!("../../examples/demo-study.json")).unwrap();
        let plan = demo.plan().unwrap();
        let jobs: Vec<usize> = plan.sweeps.iter().map(|s| s.2.len()).collect();
        assert_eq!(jobs, [1, 3], "z0 = 3 with δz = 2 would start the near-wall cell (1.386 a from its centroid to its rim, edge-on) within 0.05 a of the wall");
    }

    #[test]
    fn bad_studies_name_their_field() {
        let with = |f: &dyn Fn(&mut StudyRequest)| {
            let mut r = request(None);
            f(&mut r);
            r.plan().unwrap_err().field
        };
        assert_eq!(with(&|r| r.lz = -1.0), "lz");
        assert_eq!(with(&|r| r.ca = f64::NAN), "ca");
        assert_eq!(with(&|r| r.ht = vec![]), "ht");
        assert_eq!(with(&|r| r.d_bar = -0.1), "d_bar");
        for draws in [0, uncertainty::MAX_DRAWS + 1] {
            assert_eq!(
                with(&|r| r.uncertainty = Some(StudyUncertainty { draws, seed: 1 })),
                "uncertainty.draws"
            );
        }
        assert_eq!(with(&|r| r.ht = vec![0.1, 1.5]), "ht[1]");
        assert_eq!(
            with(&|r| r.trace = Some(TraceSpecies::Sphere { diameter_um: -1.0 })),
            "trace.diameter_um"
        );
        assert_eq!(
            with(&|r| r.trace = Some(TraceSpecies::Sphere { diameter_um: 0.1 })),
            "trace.diameter_um"
        );
        assert_eq!(
            with(&|r| r.grid.dz = Some(Axis::List(vec![-1.0, 1.0]))),
            "grid.dz[0]"
        );
        assert_eq!(
            with(&|r| r.grid.dy = Some(Axis::List(vec![1.0, 0.0]))),
            "grid.dy"
        );
        assert_eq!(
            with(&|r| r.grid.lift_z0 = Some(Axis::List(vec![0.1]))),
            "grid.lift_z0[0]"
        );
        assert_eq!(with(&|r| r.grid.z0 = Some(Axis::List(vec![0.2]))), "grid");
        // Rules that are not a start's height name the grid's field, not "grid".
        assert_eq!(with(&|r| r.grid.dx = Some(3.0)), "grid.dx");
        assert_eq!(
            with(&|r| r.grid.dy = Some(Axis::List(vec![0.0, 20.0]))),
            "grid.dy[1]"
        );
        assert_eq!(
            with(&|r| r.grid.lift_z0 = Some(Axis::List(vec![2.0, 2.0]))),
            "grid.lift_z0"
        );
        let unknown = StudyRequest::from_json(
            br#"{"lz": 12, "ca": 1, "fidelity": "draft", "ht": [0.1], "grid": {"dq": [1]}}"#,
        )
        .unwrap_err();
        assert!(unknown.field.starts_with("grid"), "{unknown:?}");
    }

    /// A store on a fresh database in its own directory.
    async fn fresh_store(tag: &str) -> (std::path::PathBuf, Store) {
        let dir = std::env::temp_dir().join(format!("hemoflux-study-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let store = Store::open(&dir.join("db.sqlite")).await.unwrap();
        (dir, store)
    }

    /// With the real store: a study waits while its jobs are queued; a job that fails for good fails
    /// the study naming its role and the job's message, once; a retry queues the job again and sets
    /// the study running; a study whose job failed earlier fails as soon as it is checked.
    #[tokio::test]
    async fn a_failed_job_fails_its_study_once_and_a_retry_runs_it_again() {
        let (dir, store) = fresh_store("fail").await;
        let mut r = request(None);
        r.grid = GridRequest {
            z0: Some(Axis::List(vec![4.0])),
            dy: Some(Axis::List(vec![0.0])),
            dz: Some(Axis::List(vec![2.5])),
            ..GridRequest::default()
        };
        let plan = r.plan().unwrap();
        let stored = serde_json::to_value(&r).unwrap();
        let (id, _) = store.submit_study(&stored, &plan.sweeps).await.unwrap();
        advance(&store).await.unwrap();
        assert_eq!(store.study(id).await.unwrap().unwrap().state, "running");
        let lease = store.lease("w", "h", 60_000).await.unwrap().unwrap();
        assert!(store
            .fail(
                &lease.job_id,
                &lease.lease_token,
                "the cell left the channel",
                false
            )
            .await
            .unwrap());
        advance(&store).await.unwrap();
        let row = store.study(id).await.unwrap().unwrap();
        assert_eq!((row.state.as_str(), row.solves), ("failed", 0));
        let error = row.error.unwrap();
        assert!(
            error.contains("the cell left the channel") && error.contains(&lease.job_id),
            "{error}"
        );
        let again = StudyEnd::Cancelled {
            reason: "late".into(),
        };
        assert!(
            !store.end_study(id, &again).await.unwrap(),
            "a study ends once"
        );
        let (second, _) = store.submit_study(&stored, &plan.sweeps).await.unwrap();
        advance(&store).await.unwrap();
        assert_eq!(store.study(second).await.unwrap().unwrap().state, "failed");
        assert_eq!(store.retry_study(id).await.unwrap(), Some(1));
        assert_eq!(store.study(id).await.unwrap().unwrap().state, "running");
        assert_eq!(
            store.retry_study(id).await.unwrap(),
            None,
            "running: nothing to retry"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// With the real store: a failed collision job does not end a study while its table has other
    /// outcomes; the study waits for them and solves without it, naming it in `left_out`.
    #[tokio::test]
    async fn a_failed_collision_is_left_out_and_the_study_solves_without_it() {
        let (dir, store) = fresh_store("left").await;
        let mut r = request(None);
        r.d_bar = 0.014;
        r.grid = GridRequest {
            z0: Some(Axis::List(vec![3.0, 4.5])),
            dy: Some(Axis::List(vec![0.0])),
            dz: Some(Axis::List(vec![1.0, 2.0])),
            ..GridRequest::default()
        };
        let plan = r.plan().unwrap();
        let (id, _) = store
            .submit_study(&serde_json::to_value(&r).unwrap(), &plan.sweeps)
            .await
            .unwrap();
        let prov = Provenance {
            worker: "w".into(),
            host: "h".into(),
            started_ms: 0,
            ended_ms: 1,
            cpu_seconds: 1.0,
        };
        let mut failed = None;
        while let Some(lease) = store.lease("w", "h", 60_000).await.unwrap() {
            let spec = serde_json::to_value(&lease.spec).unwrap();
            let output = match spec["kind"].as_str() {
                Some("lift") => json!({ "xi": 0.085, "alpha": 1.36 }),
                // The first collision fails for good; the study goes on.
                _ if failed.is_none() => {
                    store
                        .fail(
                            &lease.job_id,
                            &lease.lease_token,
                            "overlap at step 7",
                            false,
                        )
                        .await
                        .unwrap();
                    failed = Some(lease.job_id.clone());
                    advance(&store).await.unwrap();
                    assert_eq!(store.study(id).await.unwrap().unwrap().state, "running");
                    continue;
                }
                _ => {
                    let (z0, dz) = (spec["z0"].as_f64().unwrap(), spec["dz"].as_f64().unwrap());
                    json!({
                        "z_final_near_center": z0, "z_final_near_wall": z0 - dz,
                        "delta_near_center": 0.3 / dz, "delta_near_wall": -0.1 / dz,
                    })
                }
            };
            store
                .complete(&lease.job_id, &lease.lease_token, &output, &prov)
                .await
                .unwrap();
        }
        advance(&store).await.unwrap();
        let row = store.study(id).await.unwrap().unwrap();
        assert_eq!(row.state, "done", "{:?}", row.error);
        let profile = row.profile.unwrap();
        let left_out = profile["left_out"].as_array().unwrap();
        assert_eq!(left_out.len(), 1, "{left_out:?}");
        assert_eq!(left_out[0]["job_id"].as_str(), failed.as_deref());
        assert!(left_out[0]["error"]
            .as_str()
            .unwrap()
            .contains("overlap at step 7"));
        assert_eq!(profile["summaries"].as_array().unwrap().len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// With the real store: a study cancelled while every job of it runs (nothing queued to
    /// cancel) ends cancelled at its next check, and takes no adaptive round after.
    #[tokio::test]
    async fn a_study_cancelled_with_every_job_running_ends_cancelled() {
        let (dir, store) = fresh_store("cxl").await;
        let mut r = request(None);
        r.grid = GridRequest {
            z0: Some(Axis::List(vec![4.0])),
            dy: Some(Axis::List(vec![0.0])),
            dz: Some(Axis::List(vec![2.5])),
            ..GridRequest::default()
        };
        r.target = Some(
            serde_json::from_value(json!({"quantity": "cfl_thickness_a", "tolerance": 1e-9}))
                .unwrap(),
        );
        let plan = r.plan().unwrap();
        let (id, _) = store
            .submit_study(&serde_json::to_value(&r).unwrap(), &plan.sweeps)
            .await
            .unwrap();
        while store.lease("w", "h", 60_000).await.unwrap().is_some() {}
        let mut cancelled = 0;
        for (_, sweep) in store.study_sweeps(id).await.unwrap() {
            cancelled += store.cancel_sweep(sweep).await.unwrap();
        }
        assert_eq!(cancelled, 0, "every job was running");
        advance(&store).await.unwrap();
        let row = store.study(id).await.unwrap().unwrap();
        assert_eq!((row.state.as_str(), row.solves), ("cancelled", 0));
        assert!(!store.advance_round(id, 0, &json!({}), &[]).await.unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A store in a fresh directory with a small adaptive study submitted (starts z0 = 3, 4.5, δy = 0,
    /// δz = 1, 2; D̄ = 0.014; l in a to 1e-9, never reached), with its plan and id.
    async fn small_adaptive_study(
        tag: &str,
        draws: usize,
        seed: u64,
        budget: u32,
        per_round: u32,
    ) -> (std::path::PathBuf, Store, StudyPlan, i64) {
        let (dir, store) = fresh_store(tag).await;
        let mut r = request(None);
        r.d_bar = 0.014;
        r.uncertainty = Some(StudyUncertainty { draws, seed });
        r.grid = GridRequest {
            z0: Some(Axis::List(vec![3.0, 4.5])),
            dy: Some(Axis::List(vec![0.0])),
            dz: Some(Axis::List(vec![1.0, 2.0])),
            ..GridRequest::default()
        };
        r.target = Some(
            serde_json::from_value(json!({
                "quantity": "cfl_thickness_a", "tolerance": 1e-9, "budget_jobs": budget,
                "per_round": per_round
            }))
            .unwrap(),
        );
        let plan = r.plan().unwrap();
        let (id, _) = store
            .submit_study(&serde_json::to_value(&r).unwrap(), &plan.sweeps)
            .await
            .unwrap();
        (dir, store, plan, id)
    }

    fn provenance() -> Provenance {
        Provenance {
            worker: "w".into(),
            host: "h".into(),
            started_ms: 0,
            ended_ms: 1,
            cpu_seconds: 1.0,
        }
    }

    /// A synthetic result: a standard pass's Δ is the draft's moved by a tenth, its late change a
    /// tenth as large.
    fn synthetic(spec: &JobSpec) -> Value {
        let spec = serde_json::to_value(spec).unwrap();
        let tier = if spec["fidelity"] == "standard" {
            0.1
        } else {
            1.0
        };
        match spec["kind"].as_str() {
            Some("lift") => json!({ "xi": 0.085, "alpha": 1.36 }),
            _ => {
                let (z0, dz) = (spec["z0"].as_f64().unwrap(), spec["dz"].as_f64().unwrap());
                json!({
                    "z_final_near_center": z0, "z_final_near_wall": z0 - dz,
                    "delta_near_center": 0.3 / dz * (1.1 - tier / 10.0),
                    "delta_near_wall": -0.1 / dz,
                    "delta_change_late": [0.02 * tier * z0, 0.01 * tier],
                })
            }
        }
    }

    /// With the real store: with two promotions open at a time, one that ends frees its place at
    /// once (a round is taken with the other still open); a check that finds nothing new takes no
    /// round; with the budget of three spent the study waits for the open jobs, then ends.
    #[tokio::test]
    async fn an_adaptive_round_is_taken_as_soon_as_a_promotion_ends() {
        let (dir, store, plan, id) = small_adaptive_study("roll", 10, 5, 3, 2).await;
        let prov = provenance();
        let run_one = || async {
            let lease = store.lease("w", "h", 60_000).await.unwrap().unwrap();
            let output = synthetic(&lease.spec);
            store
                .complete(&lease.job_id, &lease.lease_token, &output, &prov)
                .await
                .unwrap();
            advance(&store).await.unwrap();
        };
        for _ in plan.sweeps.iter().flat_map(|s| &s.2) {
            run_one().await;
        }
        let rounds = store.study_rounds(id).await.unwrap();
        assert_eq!(rounds.len(), 1);
        assert_eq!(rounds[0]["promoted"].as_array().unwrap().len(), 2);
        assert_eq!(store.refinement_in_flight(id).await.unwrap(), 2);
        run_one().await;
        let rounds = store.study_rounds(id).await.unwrap();
        assert_eq!(rounds.len(), 2, "{rounds:?}");
        let promoted = rounds[1]["promoted"].as_array().map(Vec::len);
        assert_eq!(
            (rounds[1]["in_flight"].as_i64(), promoted),
            (Some(1), Some(1))
        );
        advance(&store).await.unwrap();
        assert_eq!(
            store.study_rounds(id).await.unwrap().len(),
            2,
            "nothing new, no round"
        );
        run_one().await;
        assert_eq!(
            store.study_rounds(id).await.unwrap().len(),
            2,
            "budget spent: it waits"
        );
        assert_eq!(store.study(id).await.unwrap().unwrap().state, "running");
        run_one().await;
        let row = store.study(id).await.unwrap().unwrap();
        assert_eq!(
            (row.state.as_str(), row.solves),
            ("done", 1),
            "{:?}",
            row.error
        );
        let adaptive = &row.profile.unwrap()["adaptive"];
        assert_eq!(adaptive["stopped"], "budget spent");
        assert_eq!(adaptive["promoted_jobs"], 3);
        assert_eq!(adaptive["rounds"].as_array().unwrap().len(), 3);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// With the real store: an adaptive study runs its grid, then rounds of one promotion each (the
    /// largest contribution's job one tier up) until its budget of two is spent; every round's
    /// report is stored once, the promoted entries replace their draft rows in the assembly, and
    /// the study is solved once.
    #[tokio::test]
    async fn an_adaptive_study_promotes_round_by_round_until_its_budget_is_spent() {
        let (dir, store, plan, id) = small_adaptive_study("adapt", 40, 3, 2, 1).await;
        let grid_jobs: usize = plan.sweeps.iter().map(|s| s.2.len()).sum();
        let prov = provenance();
        let mut ran = Vec::new();
        for _ in 0..20 {
            while let Some(lease) = store.lease("w", "h", 60_000).await.unwrap() {
                let output = synthetic(&lease.spec);
                ran.push(lease.job_id.clone());
                store
                    .complete(&lease.job_id, &lease.lease_token, &output, &prov)
                    .await
                    .unwrap();
            }
            advance(&store).await.unwrap();
            if store.study(id).await.unwrap().unwrap().state != "running" {
                break;
            }
        }
        let row = store.study(id).await.unwrap().unwrap();
        assert_eq!(
            (row.state.as_str(), row.solves),
            ("done", 1),
            "{:?}",
            row.error
        );
        let mut unique = ran.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), ran.len(), "no job ran twice");
        assert_eq!(ran.len(), grid_jobs + 2);
        let adaptive = &row.profile.as_ref().unwrap()["adaptive"];
        assert_eq!(adaptive["stopped"], "budget spent");
        assert_eq!(adaptive["promoted_jobs"], 2);
        let rounds = adaptive["rounds"].as_array().unwrap();
        assert_eq!(rounds.len(), 3, "{rounds:?}");
        assert_eq!(store.study_rounds(id).await.unwrap().len(), 2);
        for (k, round) in rounds.iter().enumerate() {
            assert_eq!(round["round"], k);
            assert!(round["half_width"].as_f64().unwrap() > 0.0, "{round}");
        }
        // Each promotion's pass is ten times as settled: the interval narrows.
        let width = |k: usize| rounds[k]["half_width"].as_f64().unwrap();
        assert!(width(2) < width(1) && width(1) < width(0), "{rounds:?}");
        // The first promotion is the largest-ranked input, one tier up.
        let first = &rounds[0]["promoted"][0];
        assert_eq!(first["input"], rounds[0]["ranked"][0]["input"]);
        assert_eq!(first["spec"]["fidelity"], "standard");
        // Its standard result replaced the draft row in the final assembly.
        let z0 = first["spec"]["z0"].as_f64().unwrap();
        let dz = first["spec"]["dz"].as_f64().unwrap();
        let input = row.input.unwrap();
        let t = &input["tables"]["cc"];
        let iz = t["z"]
            .as_array()
            .unwrap()
            .iter()
            .position(|z| z.as_f64() == Some(z0))
            .unwrap();
        let idz = t["dz"]
            .as_array()
            .unwrap()
            .iter()
            .position(|d| d.as_f64() == Some(dz))
            .unwrap();
        let promoted = t["near_center"][iz][0][idz].as_f64().unwrap();
        assert!((promoted - 0.3 / dz * 1.09).abs() < 1e-12, "{promoted}");
        assert!(
            !store.advance_round(id, 5, &json!({}), &[]).await.unwrap(),
            "a done study takes no round"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Where an entry ran at two tiers, their difference is the tier error: every entry still below
    /// the top tier takes it in quadrature, the promoted one does not; without two tiers nothing is
    /// added.
    #[test]
    fn entries_below_the_top_tier_carry_the_measured_tier_error() {
        let at = |fidelity: &str, dz: f64, center: f64, late: f64| {
            let mut r = collision(3.0, dz, center, 0.05);
            r.spec["fidelity"] = json!(fidelity);
            r.output.as_mut().unwrap()["delta_change_late"] = json!([late, 0.0]);
            r
        };
        let rows = vec![
            at("draft", 1.0, 0.10, 0.003),
            at("standard", 1.0, 0.14, 0.001),
            at("draft", 2.0, 0.20, 0.004),
        ];
        let t = tier_error(&rows).unwrap().unwrap();
        assert_eq!((t.top.as_str(), t.pairs), ("standard", 1));
        assert!(
            (t.rms[0] - 0.04).abs() < 1e-15 && t.rms[1].abs() < 1e-15,
            "{t:?}"
        );
        let kept = top_tier(rows.clone());
        let s = cached_sigmas(12.0, &kept, None, Some(&t)).unwrap();
        let k = 5; // z = 3
        assert!(
            (s.near_center[k][0][0] - 0.001).abs() < 1e-15,
            "the promoted entry's own"
        );
        assert!(
            (s.near_center[k][0][1] - 0.004f64.hypot(0.04)).abs() < 1e-15,
            "{:?}",
            s.near_center[k]
        );
        assert!(tier_error(&[rows[0].clone(), rows[2].clone()])
            .unwrap()
            .is_none());
    }

    /// The prior is what the shipped draft and standard passes of the δz series say (their
    /// `summary.json`, written by `hemoflux run collision --out`), to the constant's digits.
    #[test]
    fn the_draft_tier_prior_is_the_shipped_series_rms() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/collisions");
        let delta = |tier: &str, dz: &str| -> [f64; 2] {
            let path = root.join(format!(
                "lz12-ca1-{tier}-continued-numerics3/dz{dz}/summary.json"
            ));
            let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            assert_eq!(v["inputs"]["settle_time"], json!(110.0), "{path:?}");
            assert_eq!(v["outcome"]["kind"], json!("settled"), "{path:?}");
            ["delta_near_center", "delta_near_wall"].map(|k| v[k].as_f64().unwrap())
        };
        let dzs = ["1.5", "2", "2.5", "3"];
        let mut sum = [0.0; 2];
        for dz in dzs {
            let (lo, hi) = (delta("draft", dz), delta("standard", dz));
            for k in 0..2 {
                sum[k] += (hi[k].abs() - lo[k].abs()).powi(2);
            }
        }
        assert_eq!(dzs.len(), DRAFT_CC_TIER_PRIOR_PAIRS);
        for k in 0..2 {
            let rms = (sum[k] / dzs.len() as f64).sqrt();
            assert!(
                (rms - DRAFT_CC_TIER_PRIOR[k]).abs() < 1e-6,
                "body {k}: {rms} against {}",
                DRAFT_CC_TIER_PRIOR[k]
            );
        }
    }

    /// A cell–cell role all at draft carries the prior against standard; measured pairs are pooled
    /// with it; a trace's role without two tiers carries none; an error measured against the fine
    /// tier is left as measured, and never reaches an entry at the top tier.
    #[test]
    fn cell_entries_carry_the_draft_prior_pooled_with_what_a_study_measured() {
        let at = |fidelity: &str, dz: f64, center: f64| {
            let mut r = collision(3.0, dz, center, 0.05);
            r.spec["fidelity"] = json!(fidelity);
            r.output.as_mut().unwrap()["delta_change_late"] = json!([0.0, 0.0]);
            r
        };
        let drafts = vec![at("draft", 1.0, 0.10), at("draft", 2.0, 0.20)];
        let results = vec![
            ("cc".to_string(), drafts.clone()),
            ("pp".to_string(), drafts.clone()),
        ];
        let t = role_tier_error(&results, &["cc"]).unwrap().unwrap();
        assert_eq!(
            (t.top.as_str(), t.rms, t.pairs, t.prior_pairs),
            ("standard", DRAFT_CC_TIER_PRIOR, 0, 4)
        );
        assert!(role_tier_error(&results, &["pp"]).unwrap().is_none());
        let s = cached_sigmas(12.0, &drafts, None, Some(&t)).unwrap();
        let k = 5; // z = 3, δz = 1
        assert!((s.near_center[k][0][1] - DRAFT_CC_TIER_PRIOR[0]).abs() < 1e-15);
        assert!((s.near_wall[k][0][1] - DRAFT_CC_TIER_PRIOR[1]).abs() < 1e-15);

        let mut measured = drafts.clone();
        measured.push(at("standard", 1.0, 0.14));
        let results = vec![("cc".to_string(), measured)];
        let t = role_tier_error(&results, &["cc"]).unwrap().unwrap();
        let want = ((0.04f64.powi(2) + 4.0 * DRAFT_CC_TIER_PRIOR[0].powi(2)) / 5.0).sqrt();
        assert!((t.rms[0] - want).abs() < 1e-15, "{t:?}");
        assert_eq!((t.pairs, t.prior_pairs), (1, 4));

        let fine = vec![at("standard", 1.0, 0.10), at("fine", 1.0, 0.13)];
        let t = role_tier_error(&[("cc".to_string(), fine.clone())], &["cc"])
            .unwrap()
            .unwrap();
        assert_eq!((t.top.as_str(), t.prior_pairs), ("fine", 0));
        assert!((t.rms[0] - 0.03).abs() < 1e-15);
        let s = cached_sigmas(12.0, &top_tier(fine), None, Some(&t)).unwrap();
        assert!(
            s.near_center[k][0][0].abs() < 1e-15,
            "the fine entry's own σ"
        );
    }

    /// Of each input the done rows of the highest tier that ran are kept, every phase of it.
    #[test]
    fn the_assembly_takes_each_inputs_highest_tier() {
        let at = |fidelity: &str, phase: u32, dz: f64| {
            let mut r = collision(3.0, dz, 0.1, 0.05);
            r.spec["fidelity"] = json!(fidelity);
            r.spec["phase"] = json!(phase);
            r
        };
        let mut pending = at("fine", 0, 1.0);
        pending.output = None;
        let rows = vec![
            at("draft", 0, 1.0),
            at("draft", 1, 1.0),
            at("standard", 0, 1.0),
            pending,
            at("draft", 0, 2.0),
            at("draft", 1, 2.0),
        ];
        let kept: Vec<(String, u64, f64)> = top_tier(rows)
            .iter()
            .map(|r| {
                (
                    r.spec["fidelity"].as_str().unwrap().to_string(),
                    r.spec["phase"].as_u64().unwrap(),
                    r.spec["dz"].as_f64().unwrap(),
                )
            })
            .collect();
        assert_eq!(
            kept,
            [
                ("standard".to_string(), 0, 1.0),
                ("draft".to_string(), 0, 2.0),
                ("draft".to_string(), 1, 2.0)
            ]
        );
    }

    fn row(spec: Value, output: Value) -> ResultRow {
        ResultRow {
            job_id: "j".into(),
            spec,
            state: "done".into(),
            output: Some(output),
            worker: None,
            cpu_seconds: None,
            error: None,
        }
    }

    fn collision(z0: f64, dz: f64, center: f64, wall: f64) -> ResultRow {
        row(
            json!({ "z0": z0, "dy": 0.0, "dz": dz }),
            json!({
                "z_final_near_center": z0, "z_final_near_wall": z0 - dz,
                "delta_near_center": center, "delta_near_wall": -wall,
            }),
        )
    }

    /// The results of one start that differ only in their phase are one entry: Δ their mean, the
    /// spread their sample standard deviation, the late change the mean's, beside the largest of
    /// any phase; the table takes the
    /// mean. A study's grid takes phases in [1, 64], each phase one job of every collision sweep.
    #[test]
    fn phases_of_one_start_are_one_entry_and_its_mean_enters_the_table() {
        let phased = |phase: u32, center: f64, late: f64| {
            let mut r = collision(3.0, 1.0, center, 0.05);
            r.spec["phase"] = json!(phase);
            if phase == 0 {
                r.spec.as_object_mut().unwrap().remove("phase");
            }
            r.output.as_mut().unwrap()["delta_change_late"] = json!([late, 0.0]);
            r
        };
        let rows = vec![
            phased(0, 0.1, 0.01),
            collision(3.0, 2.0, 0.4, 0.02),
            phased(2, 0.3, -0.03),
            phased(1, 0.2, 0.0),
        ];
        let e = entries(&rows).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].phases, [0, 1, 2]);
        assert!((e[0].delta[0] - 0.2).abs() < 1e-15 && (e[0].delta[1] + 0.05).abs() < 1e-15);
        assert!((e[0].spread[0] - 0.1).abs() < 1e-15 && e[0].spread[1].abs() < 1e-15);
        assert!((e[0].standard_error[0] - 0.1 / 3f64.sqrt()).abs() < 1e-15);
        assert!((e[0].late_change[0] + 0.02 / 3.0).abs() < 1e-15 && e[0].late_change[1] == 0.0);
        assert_eq!(e[0].largest_late_change, [0.03, 0.0]);
        assert_eq!((e[1].phases.clone(), e[1].spread), (vec![0], [0.0; 2]));
        let t = cached_table(12.0, &rows, None).unwrap();
        let k = t.z.iter().position(|&z| z == 3.0).unwrap();
        assert!(
            (t.near_center[k][0][0] - 0.2).abs() < 1e-15,
            "{:?}",
            t.near_center
        );
        let mut r = request(None);
        r.grid.phases = Some(0);
        assert_eq!(r.plan().unwrap_err().field, "grid.phases");
        r.grid = GridRequest {
            z0: Some(Axis::List(vec![4.0])),
            dy: Some(Axis::List(vec![0.0, 1.0])),
            dz: Some(Axis::List(vec![1.0, 2.0])),
            phases: Some(3),
            ..GridRequest::default()
        };
        let plan = r.plan().unwrap();
        let cc = &plan.sweeps.iter().find(|s| s.0 == "cc").unwrap().2;
        assert_eq!(cc.len(), 12);
        let phases: Vec<u32> = cc
            .iter()
            .map(|j| match j {
                JobSpec::Collision { phase, .. } => *phase,
                _ => unreachable!(),
            })
            .collect();
        assert_eq!(phases, [0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2]);
    }

    /// The lift law comes from the lowest start with a fit; tables.cp takes the platelet's
    /// displacement near the center from cp and near the wall from pc; |Δ| is tabulated.
    #[test]
    fn assembly_takes_each_table_from_its_sweeps() {
        let mut r = request(Some(TraceSpecies::Platelet));
        r.grid = GridRequest {
            z0: Some(Axis::List(vec![3.0])),
            dy: Some(Axis::List(vec![0.0])),
            dz: Some(Axis::List(vec![1.0])),
            ..GridRequest::default()
        };
        r.plan().expect("the study plans");
        let lift = vec![
            row(json!({ "z0": 3.0 }), json!({ "xi": 0.2, "alpha": 1.0 })),
            row(json!({ "z0": 2.0 }), json!({ "xi": 0.07, "alpha": 1.3 })),
            row(json!({ "z0": 1.5 }), json!({ "xi": null, "alpha": null })),
        ];
        let results = vec![
            ("lift".to_string(), lift),
            ("cc".to_string(), vec![collision(3.0, 1.0, 0.1, 0.05)]),
            ("cp".to_string(), vec![collision(3.0, 1.0, 0.3, 0.01)]),
            ("pc".to_string(), vec![collision(3.0, 1.0, 0.02, 0.2)]),
            ("pp".to_string(), vec![collision(3.0, 1.0, 0.04, 0.03)]),
        ];
        let (input, law) = assemble(&r, &results).unwrap();
        assert_eq!((law.xi, law.alpha, law.z0), (0.07, 1.3, 2.0));
        let t = &input["tables"];
        // z axis 0.5 … 3; the near-center body ended at 3, the near-wall one at 2.
        assert_eq!(t["cp"]["z"].as_array().unwrap().len(), 6);
        assert_eq!(t["cp"]["near_center"][5][0][0], 0.3);
        assert_eq!(t["cp"]["near_wall"][3][0][0], 0.2);
        assert_eq!(t["cc"]["near_wall"][0][0][0], 0.05);
        assert_eq!(t["pp"]["near_center"][0][0][0], 0.04);
        assert_eq!(input["trace"]["species"], "platelet");
        TheoryInput::from_json(&input.to_string())
            .unwrap()
            .validate()
            .unwrap();
        let missing = assemble(&r, &results[..3]).unwrap_err();
        assert!(
            missing.contains("pc: no results") || missing.contains("and pc: no results"),
            "{missing}"
        );
    }

    /// A study's solve keeps the hematocrits that solve and lists the others with their cause; it
    /// fails only when none solves.
    #[test]
    fn a_solve_keeps_the_hematocrits_that_solve() {
        let input = serde_json::from_str::<Value>(
            &std::fs::read_to_string(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../examples/theory-poiseuille.json"
            ))
            .unwrap(),
        )
        .unwrap();
        let out = solve(&input, &[0.2, 0.45, 0.3], None).unwrap();
        let hts: Vec<f64> = out["summaries"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["ht"].as_f64().unwrap())
            .collect();
        assert_eq!(hts, vec![0.2, 0.3]);
        assert_eq!(out["curves"].as_array().unwrap().len(), 2);
        let failed = out["failed"].as_array().unwrap();
        assert_eq!(failed.len(), 1);
        assert_eq!(failed[0]["ht"], 0.45);
        assert!(
            failed[0]["error"]
                .as_str()
                .unwrap()
                .contains("exceeds the maximum packing"),
            "{failed:?}"
        );
        let none = solve(&input, &[0.45, 0.5], None).unwrap_err();
        assert!(
            none.starts_with("Ht 0.45: ") && none.contains("; Ht 0.5: "),
            "{none}"
        );
    }
}
