//! Job specs, sweep requests and their expansion into jobs, and job identity.
//!
//! A job's identity is the SHA-256 of its canonical JSON (keys sorted, numbers normalized to ten
//! significant digits, −0 as 0) followed by the solver version: the same point is the same job in every
//! sweep of every user, and a new solver version computes it anew.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::field::FieldError;

pub use hemoflux_core::scene::lift::Orientation;

/// Version of the numerics that produce results ([`hemoflux_core::SOLVER_VERSION`]: the crate and
/// its numerics revision); part of every job's identity.
pub use hemoflux_core::SOLVER_VERSION;

/// Largest number of jobs one sweep may expand to.
pub const MAX_SWEEP_JOBS: usize = 20_000;

/// Pair kinds of a collision job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pair {
    /// Two RBCs.
    Cc,
    /// A platelet near the center and an RBC nearer the wall.
    Cp,
    /// An RBC near the center and a platelet nearer the wall (the reverse of `cp`).
    Pc,
    /// Two platelets.
    Pp,
    /// A rigid sphere (`sphere_diameter_um`) near the center and an RBC nearer the wall.
    Cs,
    /// An RBC near the center and a rigid sphere nearer the wall (the reverse of `cs`).
    Sc,
}

/// Fidelity tier of a simulation job, coarsest first (the order compares tiers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// Coarsest meshes and loosest tolerances.
    Draft,
    /// The default tier.
    Standard,
    /// The reference tier.
    Fine,
}

/// One unit of work. Lengths in a, Ca dimensionless.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum JobSpec {
    /// A diagnostic job: `work` rounds of a fixed-point recurrence from `seed`. It exercises the sweep
    /// machinery (leases, crashes, retries, caching) with a deterministic, checkable output.
    Probe {
        /// Millions of recurrence steps.
        work: f64,
        /// Start value.
        seed: f64,
        /// Abort the worker process instead (a job that always kills its worker, for exercising crash
        /// handling). Default false.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        crash: bool,
    },
    /// One RBC released at z0 in Poiseuille flow (`hemoflux_core::scene::lift`).
    Lift {
        /// Channel height.
        lz: f64,
        /// Capillary number.
        ca: f64,
        /// Release height.
        z0: f64,
        /// Fidelity tier.
        fidelity: Fidelity,
        /// The t* budget (default: the scene's, 400; it also stops at L_z/2 − 1/2).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        t_star_max: Option<f64>,
        /// The cell's orientation at release (default vorticity; left out of the identity when
        /// default, so jobs specified before the field existed keep theirs).
        #[serde(default, skip_serializing_if = "Orientation::is_default")]
        orientation: Orientation,
    },
    /// Two bodies passing each other in Poiseuille flow.
    Collision {
        /// Pair kind.
        pair: Pair,
        /// Channel height.
        lz: f64,
        /// Capillary number.
        ca: f64,
        /// Height of the near-center body.
        z0: f64,
        /// Spanwise offset of the near-wall body.
        dy: f64,
        /// Wall-normal offset of the near-wall body (it starts at z0 − dz).
        dz: f64,
        /// Streamwise start offset of the near-wall body.
        dx: f64,
        /// The separation after passing at which the run stops (default: the scene's, 14).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dx_end: Option<f64>,
        /// Sphere diameter in µm (pair `cs` only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sphere_diameter_um: Option<f64>,
        /// Fidelity tier.
        fidelity: Fidelity,
        /// Each red blood cell's orientation at release, and its lone lift's (default vorticity,
        /// left out of the identity when default; always default for `pp`, which has no cell).
        #[serde(default, skip_serializing_if = "Orientation::is_default")]
        orientation: Orientation,
        /// The release phase's index (`hemoflux_core::scene::collision::CollisionRun::release`;
        /// default 0, the release without a phase, left out of the identity so that jobs specified
        /// before phases existed keep theirs).
        #[serde(default, skip_serializing_if = "is_zero")]
        phase: u32,
        /// How long a cell pair is followed past δx_end until its Δ settles, in 1/γ̇c
        /// (`hemoflux_core::scene::collision::CollisionRun::settle_time`; absent: the run stops at
        /// δx_end, the identity jobs had before continuation existed).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        settle_time: Option<f64>,
        /// Rough contact between two rigid bodies, the roughness height in a
        /// (`hemoflux_core::scene::collision::CollisionRun::roughness`; absent: smooth bodies, the
        /// identity jobs had before rough contact existed).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        roughness: Option<f64>,
    },
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

/// Release phases a collision sweep averages each entry over unless told otherwise: one, the
/// release without a phase.
pub const DEFAULT_PHASES: u32 = 1;

fn default_phases() -> u32 {
    DEFAULT_PHASES
}

/// Default streamwise start offset of a collision's near-wall body, in a: a quarter of the 32 a box.
pub const DEFAULT_DX: f64 = 8.0;

/// Streamwise length of the periodic box, in a (docs/design.md "Defaults").
pub const BOX_LX: f64 = 32.0;

fn default_dx() -> f64 {
    DEFAULT_DX
}

impl JobSpec {
    /// The kind's name as stored.
    pub fn kind(&self) -> &'static str {
        match self {
            JobSpec::Probe { .. } => "probe",
            JobSpec::Lift { .. } => "lift",
            JobSpec::Collision { .. } => "collision",
        }
    }

    /// Canonical JSON text of the spec.
    pub fn canonical_json(&self) -> String {
        let v = serde_json::to_value(self).expect("job specs serialize");
        normalize(&v).to_string()
    }

    /// The job's identity: hex SHA-256 of the canonical JSON and the solver version.
    pub fn id(&self) -> String {
        let mut h = Sha256::new();
        h.update(self.canonical_json().as_bytes());
        h.update(b"\n");
        h.update(SOLVER_VERSION.as_bytes());
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The fidelity tier, for provenance.
    pub fn fidelity(&self) -> Option<Fidelity> {
        match self {
            JobSpec::Probe { .. } => None,
            JobSpec::Lift { fidelity, .. } | JobSpec::Collision { fidelity, .. } => Some(*fidelity),
        }
    }
}

/// Keys sorted (serde_json's map is ordered), floats rounded to ten significant digits, −0 → 0.
fn normalize(v: &Value) -> Value {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(x) if n.is_f64() => {
                let r: f64 = format!("{x:.9e}").parse().unwrap_or(x);
                let r = if r == 0.0 { 0.0 } else { r };
                serde_json::Number::from_f64(r).map_or(Value::Null, Value::Number)
            }
            _ => v.clone(),
        },
        Value::Array(a) => Value::Array(a.iter().map(normalize).collect()),
        Value::Object(m) => {
            Value::Object(m.iter().map(|(k, x)| (k.clone(), normalize(x))).collect())
        }
        other => other.clone(),
    }
}

/// Values of one sweep axis: a list, or an inclusive range `{ "from", "to", "step" }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Axis {
    /// Explicit values.
    List(Vec<f64>),
    /// from, from + step, … up to and including `to` (within 1e-9 of a step).
    Range {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// Spacing, > 0.
        step: f64,
    },
}

impl Axis {
    /// The values, checked: finite, non-empty, and a sane range.
    pub fn values(&self, field: &str) -> Result<Vec<f64>, FieldError> {
        let v = match self {
            Axis::List(v) => v.clone(),
            Axis::Range { from, to, step } => {
                if !(from.is_finite() && to.is_finite() && step.is_finite()) {
                    return Err(FieldError::new(
                        field,
                        "range bounds and step must be finite numbers",
                    ));
                }
                if *step <= 0.0 {
                    return Err(FieldError::new(format!("{field}.step"), "must be > 0"));
                }
                if to < from {
                    return Err(FieldError::new(format!("{field}.to"), "must be ≥ from"));
                }
                let n = ((to - from) / step + 1e-9).floor();
                if n > MAX_SWEEP_JOBS as f64 {
                    return Err(FieldError::new(
                        field,
                        format!("range has more than {MAX_SWEEP_JOBS} values"),
                    ));
                }
                (0..=n as usize).map(|k| from + k as f64 * step).collect()
            }
        };
        if v.is_empty() {
            return Err(FieldError::new(field, "must not be empty"));
        }
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(FieldError::new(
                format!("{field}[{k}]"),
                "must be a finite number",
            ));
        }
        Ok(v)
    }
}

/// A sweep: the cartesian product of its axes, one job per point. Parse it with
/// [`SweepRequest::from_json`], which names a bad field by its path.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SweepRequest {
    /// Diagnostic probe jobs.
    Probe(ProbeSweep),
    /// RBC lift jobs.
    Lift(LiftSweep),
    /// Pair-collision jobs.
    Collision(CollisionSweep),
}

/// `"kind": "probe"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSweep {
    /// Millions of steps per job.
    pub work: Axis,
    /// Seeds.
    pub seed: Axis,
    /// Make every job abort its worker (see [`JobSpec::Probe`]). Default false.
    #[serde(default)]
    pub crash: bool,
    /// A label for people (shown by `hemoflux list` and the dashboard), at most
    /// [`MAX_NAME_CHARS`] characters, no control characters. Not part of any job's identity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Higher runs first. Default 0.
    #[serde(default)]
    pub priority: i64,
}

/// `"kind": "lift"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftSweep {
    /// Channel height.
    pub lz: f64,
    /// Capillary numbers.
    pub ca: Axis,
    /// Release heights.
    pub z0: Axis,
    /// Fidelity tier.
    pub fidelity: Fidelity,
    /// The t* budget of every job (default: the scene's).
    #[serde(default)]
    pub t_star_max: Option<f64>,
    /// The cell's orientation at release. Default vorticity.
    #[serde(default)]
    pub orientation: Orientation,
    /// A label for people (shown by `hemoflux list` and the dashboard), at most
    /// [`MAX_NAME_CHARS`] characters, no control characters. Not part of any job's identity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Higher runs first. Default 0.
    #[serde(default)]
    pub priority: i64,
}

/// `"kind": "collision"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionSweep {
    /// Pair kind.
    pub pair: Pair,
    /// Channel height.
    pub lz: f64,
    /// Capillary numbers.
    pub ca: Axis,
    /// Heights of the near-center body.
    pub z0: Axis,
    /// Spanwise offsets.
    pub dy: Axis,
    /// Wall-normal offsets.
    pub dz: Axis,
    /// Streamwise start offset of the near-wall body. Default 8.
    #[serde(default = "default_dx")]
    pub dx: f64,
    /// The separation after passing at which every run stops (default: the scene's, 14).
    #[serde(default)]
    pub dx_end: Option<f64>,
    /// Sphere diameter in µm (pair `cs` only).
    #[serde(default)]
    pub sphere_diameter_um: Option<f64>,
    /// Fidelity tier.
    pub fidelity: Fidelity,
    /// Each red blood cell's orientation at release. Default vorticity; a `pp` sweep, which has no
    /// cell, ignores it (its jobs are the same with either).
    #[serde(default)]
    pub orientation: Orientation,
    /// Release phases per entry, 1 to 64 (default [`DEFAULT_PHASES`]): each point of the grid is
    /// run at phases 0 to `phases − 1`, one job each, and its table entry is their mean.
    #[serde(default = "default_phases")]
    pub phases: u32,
    /// How long each cell pair may be followed past δx_end until both Δ settle, in 1/γ̇c (0 to
    /// 1000; absent or 0: every run stops at δx_end). Pairs with a platelet or a sphere refuse it.
    #[serde(default)]
    pub settle_time: Option<f64>,
    /// Rough contact between the two platelets of a `pp` sweep: the roughness height in a, in
    /// (0, 0.1] (docs/collision.md "Rough contact"; absent: smooth). Other pairs refuse it.
    #[serde(default)]
    pub roughness: Option<f64>,
    /// A label for people (shown by `hemoflux list` and the dashboard), at most
    /// [`MAX_NAME_CHARS`] characters, no control characters. Not part of any job's identity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Higher runs first. Default 0.
    #[serde(default)]
    pub priority: i64,
}

fn typed<T: serde::de::DeserializeOwned>(v: Value) -> Result<T, FieldError> {
    serde_path_to_error::deserialize(v).map_err(FieldError::from_path_error)
}

/// Half-extents (x, y, z) in a of the bodies of a pair, for start-overlap and wall checks: the RBC's
/// rest shape is 7.82 µm across and 2.57 µm thick; the platelet 2.8 × 0.7 µm.
fn half_extents(pair: Pair, sphere_diameter_um: Option<f64>) -> ([f64; 3], [f64; 3]) {
    let rbc = [3.91 / 2.82, 3.91 / 2.82, 1.285 / 2.82];
    let platelet = [1.4 / 2.82, 1.4 / 2.82, 0.35 / 2.82];
    let sphere = {
        let r = 0.5 * sphere_diameter_um.unwrap_or(1.0) / 2.82;
        [r, r, r]
    };
    match pair {
        Pair::Cc => (rbc, rbc),
        Pair::Cp => (platelet, rbc),
        Pair::Pc => (rbc, platelet),
        Pair::Pp => (platelet, platelet),
        Pair::Cs => (sphere, rbc),
        Pair::Sc => (rbc, sphere),
    }
}

fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

/// The longest label a sweep or a study may carry, in characters.
pub const MAX_NAME_CHARS: usize = 200;

/// Checks a sweep's or a study's label: at most [`MAX_NAME_CHARS`] characters, none of them a
/// control character or an invisible one that reorders or hides text (the bidirectional
/// overrides and isolates, zero-width characters, the byte-order mark). Any other text is allowed;
/// whoever shows it escapes it.
pub fn check_name(field: &str, name: Option<&str>) -> Result<(), FieldError> {
    let Some(name) = name else {
        return Ok(());
    };
    let chars = name.chars().count();
    if chars > MAX_NAME_CHARS {
        return Err(FieldError::new(
            field,
            format!("{chars} characters, more than the {MAX_NAME_CHARS} allowed"),
        ));
    }
    if let Some(c) = name.chars().find(|c| c.is_control()) {
        return Err(FieldError::new(
            field,
            format!("holds the control character {:?}", c),
        ));
    }
    let invisible = |c: char| {
        matches!(c, '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2060}'..='\u{2064}'
            | '\u{2066}'..='\u{2069}' | '\u{feff}')
    };
    if let Some(c) = name.chars().find(|&c| invisible(c)) {
        return Err(FieldError::new(
            field,
            format!("holds the invisible character U+{:04X}", c as u32),
        ));
    }
    Ok(())
}

fn check_count(n: usize) -> Result<(), FieldError> {
    if n > MAX_SWEEP_JOBS {
        return Err(FieldError::new(
            "grid",
            format!("expands to {n} jobs, more than the cap of {MAX_SWEEP_JOBS}"),
        ));
    }
    Ok(())
}

impl SweepRequest {
    /// Parses a request body: a JSON object whose `kind` selects the sweep type.
    pub fn from_json(body: &[u8]) -> Result<Self, FieldError> {
        let mut v: Value = crate::body::object(body)?;
        let obj = v
            .as_object_mut()
            .ok_or_else(|| FieldError::new("body", "must be a JSON object"))?;
        let kind = obj
            .remove("kind")
            .ok_or_else(|| FieldError::new("kind", "missing field `kind`"))?;
        match kind.as_str() {
            Some("probe") => Ok(SweepRequest::Probe(typed(v)?)),
            Some("lift") => Ok(SweepRequest::Lift(typed(v)?)),
            Some("collision") => Ok(SweepRequest::Collision(typed(v)?)),
            _ => Err(FieldError::new(
                "kind",
                format!("expected \"probe\", \"lift\" or \"collision\", got {kind}"),
            )),
        }
    }

    /// The sweep's label, if it has one.
    pub fn name(&self) -> Option<&str> {
        match self {
            SweepRequest::Probe(s) => s.name.as_deref(),
            SweepRequest::Lift(s) => s.name.as_deref(),
            SweepRequest::Collision(s) => s.name.as_deref(),
        }
    }

    /// The sweep's priority.
    pub fn priority(&self) -> i64 {
        match self {
            SweepRequest::Probe(s) => s.priority,
            SweepRequest::Lift(s) => s.priority,
            SweepRequest::Collision(s) => s.priority,
        }
    }

    /// Validates every field and expands the grid, in axis order.
    pub fn expand(&self) -> Result<Vec<JobSpec>, FieldError> {
        check_name("name", self.name())?;
        match self {
            SweepRequest::Probe(s) => s.expand(),
            SweepRequest::Lift(s) => s.expand(),
            SweepRequest::Collision(s) => s.expand(),
        }
    }
}

impl ProbeSweep {
    fn expand(&self) -> Result<Vec<JobSpec>, FieldError> {
        let ProbeSweep {
            work, seed, crash, ..
        } = self;
        let (w, s) = (work.values("work")?, seed.values("seed")?);
        check_count(w.len() * s.len())?;
        for (k, &x) in w.iter().enumerate() {
            if !(x > 0.0 && x <= 1e4) {
                return Err(FieldError::new(
                    format!("work[{k}]"),
                    "must lie in (0, 10000] million steps",
                ));
            }
        }
        Ok(w.iter()
            .flat_map(|&work| {
                s.iter().map(move |&seed| JobSpec::Probe {
                    work,
                    seed,
                    crash: *crash,
                })
            })
            .collect())
    }
}

impl LiftSweep {
    fn expand(&self) -> Result<Vec<JobSpec>, FieldError> {
        let LiftSweep {
            lz,
            ca,
            z0,
            fidelity,
            t_star_max,
            orientation,
            ..
        } = self;
        positive("lz", *lz)?;
        if let Some(t) = t_star_max {
            positive("t_star_max", *t)?;
        }
        let (cas, z0s) = (ca.values("ca")?, z0.values("z0")?);
        check_count(cas.len() * z0s.len())?;
        for (k, &c) in cas.iter().enumerate() {
            positive(&format!("ca[{k}]"), c)?;
        }
        let mut jobs = Vec::with_capacity(cas.len() * z0s.len());
        for (i, &ca) in cas.iter().enumerate() {
            for (k, &z0) in z0s.iter().enumerate() {
                let spec = JobSpec::Lift {
                    lz: *lz,
                    ca,
                    z0,
                    fidelity: *fidelity,
                    t_star_max: *t_star_max,
                    orientation: *orientation,
                };
                // The scene's own checks, with the field's path in the sweep.
                if let Err(hemoflux_core::scene::lift::LiftError::Input { field, reason }) =
                    lift_run(&spec).map(|r| r.validate()).unwrap_or(Ok(()))
                {
                    let path = match field {
                        "z0" | "z_stop" => format!("z0[{k}]"),
                        "ca" => format!("ca[{i}]"),
                        other => other.to_string(),
                    };
                    return Err(FieldError::new(path, reason));
                }
                jobs.push(spec);
            }
        }
        Ok(jobs)
    }
}

impl CollisionSweep {
    fn expand(&self) -> Result<Vec<JobSpec>, FieldError> {
        let CollisionSweep {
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
            phases,
            settle_time,
            roughness,
            ..
        } = self;
        positive("lz", *lz)?;
        // No continuation is the job without one: 0 keeps the identity of before.
        let settle_time = settle_time.filter(|t| *t != 0.0);
        let max = hemoflux_core::scene::collision::MAX_PHASES;
        if !(1..=max).contains(phases) {
            return Err(FieldError::new(
                "phases",
                format!("must lie in [1, {max}], got {phases}"),
            ));
        }
        // Platelets have no release orientation: one pp job whatever the sweep says.
        let orientation = match pair {
            Pair::Pp => Orientation::default(),
            _ => *orientation,
        };
        if !(dx.is_finite() && dx.abs() <= 0.5 * BOX_LX) {
            return Err(FieldError::new(
                "dx",
                format!(
                    "must be a finite number within ±{} (half the box), got {dx}",
                    0.5 * BOX_LX
                ),
            ));
        }
        check_sphere(*pair, *sphere_diameter_um)?;
        let (cas, z0s, dys, dzs) = (
            ca.values("ca")?,
            z0.values("z0")?,
            dy.values("dy")?,
            dz.values("dz")?,
        );
        check_count(cas.len() * z0s.len() * dys.len() * dzs.len())?;
        for (k, &c) in cas.iter().enumerate() {
            positive(&format!("ca[{k}]"), c)?;
        }
        check_starts(*pair, *lz, *dx, *sphere_diameter_um, &z0s, &dys, &dzs)?;
        // The job at one point of the grid.
        let job = |ca: f64, z0: f64, dy: f64, dz: f64, phase: u32| JobSpec::Collision {
            pair: *pair,
            lz: *lz,
            ca,
            z0,
            dy,
            dz,
            dx: *dx,
            dx_end: *dx_end,
            sphere_diameter_um: *sphere_diameter_um,
            fidelity: *fidelity,
            orientation,
            phase,
            settle_time,
            roughness: *roughness,
        };
        check_scene_rules(&job, [&cas, &z0s, &dys, &dzs], *phases)?;
        check_count(cas.len() * z0s.len() * dys.len() * dzs.len() * *phases as usize)?;
        let mut jobs =
            Vec::with_capacity(cas.len() * z0s.len() * dys.len() * dzs.len() * *phases as usize);
        for &ca in &cas {
            for &z0 in &z0s {
                for &dy in &dys {
                    for &dz in &dzs {
                        for phase in 0..*phases {
                            jobs.push(job(ca, z0, dy, dz, phase));
                        }
                    }
                }
            }
        }
        Ok(jobs)
    }
}

/// A sphere diameter where the pair has a sphere, in the range the cell–sphere scene resolves, and
/// none elsewhere.
fn check_sphere(pair: Pair, sphere_diameter_um: Option<f64>) -> Result<(), FieldError> {
    match (pair, sphere_diameter_um) {
        (Pair::Cs | Pair::Sc, Some(d)) => {
            let (r_min, r_max) = hemoflux_core::scene::collision::SPHERE_RADIUS_RANGE;
            let a = hemoflux_core::theory::input::defaults::A_UM;
            if !(d.is_finite() && (2.0 * r_min * a..=2.0 * r_max * a).contains(&d)) {
                return Err(FieldError::new(
                    "sphere_diameter_um",
                    format!(
                        "must lie in [{:.3}, {:.3}] µm (the spheres the cell–sphere scene resolves), got {d}",
                        2.0 * r_min * a,
                        2.0 * r_max * a
                    ),
                ));
            }
        }
        (Pair::Cs | Pair::Sc, None) => {
            return Err(FieldError::new(
                "sphere_diameter_um",
                "required with pairs cs and sc",
            ))
        }
        (_, Some(_)) => {
            return Err(FieldError::new(
                "sphere_diameter_um",
                "only with pairs cs and sc",
            ))
        }
        (_, None) => {}
    }
    Ok(())
}

/// Every start inside the channel and no two bodies starting inside each other (their bounding
/// boxes, at the start offsets `dx`, each δy and δz).
fn check_starts(
    pair: Pair,
    lz: f64,
    dx: f64,
    sphere_diameter_um: Option<f64>,
    z0s: &[f64],
    dys: &[f64],
    dzs: &[f64],
) -> Result<(), FieldError> {
    let (near_center, near_wall) = half_extents(pair, sphere_diameter_um);
    for (k, &z) in z0s.iter().enumerate() {
        if z < near_center[2] || z > lz - near_center[2] {
            return Err(FieldError::start_not_run(
                format!("z0[{k}]"),
                format!("{z} puts the near-center body inside a wall"),
            ));
        }
        for (j, &d) in dzs.iter().enumerate() {
            let zw = z - d;
            if zw < near_wall[2] || zw > lz - near_wall[2] {
                return Err(FieldError::start_not_run(
                    format!("dz[{j}]"),
                    format!(
                        "z0 − dz = {zw:.3} puts the near-wall body inside a wall (z0[{k}] = {z})"
                    ),
                ));
            }
        }
    }
    for (j, &d) in dzs.iter().enumerate() {
        for (i, &y) in dys.iter().enumerate() {
            // The bodies' bounding boxes intersect: they would start inside each other.
            let apart = [dx.abs(), y.abs(), d.abs()];
            if (0..3).all(|c| apart[c] < near_center[c] + near_wall[c]) {
                return Err(FieldError::new(
                    format!("dz[{j}]"),
                    format!("dx = {dx}, dy[{i}] = {y}, dz = {d}: the bodies start overlapping"),
                ));
            }
        }
    }
    Ok(())
}

/// The collision scene's own rules for the grid's jobs (`job` of ca, z0, δy, δz and phase over the
/// `axes` ca, z0, δy, δz), with the field's path in the sweep. The rules are separable: Ca alone, δy
/// alone, (z0, δz) together, and a phase's release depends on δx and the pair alone, so one job per
/// value (pair of values) is checked, not the whole grid.
fn check_scene_rules(
    job: &dyn Fn(f64, f64, f64, f64, u32) -> JobSpec,
    axes: [&[f64]; 4],
    phases: u32,
) -> Result<(), FieldError> {
    let [cas, z0s, dys, dzs] = axes;
    // The scene's own rules, which are separable: Ca alone, δy alone, (z0, δz)
    // together.
    let probe = |i: usize, k: usize, y: usize, j: usize, phase: u32| {
        let spec = job(cas[i], z0s[k], dys[y], dzs[j], phase);
        let Some(Err(hemoflux_core::scene::collision::CollisionError::Input { field, reason })) =
            collision_run(&spec).map(|r| r.validate())
        else {
            return Ok(());
        };
        let path = match field {
            "ca" => format!("ca[{i}]"),
            "z0" => format!("z0[{k}]"),
            "dy" => format!("dy[{y}]"),
            "dz" => format!("dz[{j}]"),
            "sphere_radius" => "sphere_diameter_um".to_string(),
            "phase" => "phases".to_string(),
            other => other.to_string(),
        };
        // A refusal of z0 or δz: the scene does not run that start.
        if path.starts_with("z0") || path.starts_with("dz") {
            Err(FieldError::start_not_run(path, reason))
        } else {
            Err(FieldError::new(path, reason))
        }
    };
    let combos = (0..cas.len())
        .map(|i| (i, 0, 0, 0))
        .chain((0..dys.len()).map(|y| (0, 0, y, 0)))
        .chain((0..z0s.len()).flat_map(|k| (0..dzs.len()).map(move |j| (0, k, 0, j))));
    for (i, k, y, j) in combos {
        probe(i, k, y, j, 0)?;
    }
    // A phase's release depends on δx and the pair alone.
    for phase in 1..phases {
        probe(0, 0, 0, 0, phase)?;
    }
    Ok(())
}

/// The scene of a lift job (`None` for other kinds).
pub fn lift_run(spec: &JobSpec) -> Option<hemoflux_core::scene::lift::LiftRun> {
    use hemoflux_core::scene::lift::LiftRun;
    let JobSpec::Lift {
        lz,
        ca,
        z0,
        fidelity,
        t_star_max,
        orientation,
    } = spec
    else {
        return None;
    };
    let mut run = LiftRun::new(*lz, *ca, *z0, tier_of(*fidelity));
    if let Some(t) = t_star_max {
        run.t_star_max = *t;
    }
    run.orientation = *orientation;
    Some(run)
}

/// The scene of a collision job (`None` for other kinds).
pub fn collision_run(spec: &JobSpec) -> Option<hemoflux_core::scene::collision::CollisionRun> {
    use hemoflux_core::scene::collision::{CollisionRun, Pair as Bodies};
    let JobSpec::Collision {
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
    } = spec
    else {
        return None;
    };
    let bodies = match pair {
        Pair::Cc => Bodies::Cc,
        Pair::Pp => Bodies::Pp,
        Pair::Cp => Bodies::Cp,
        Pair::Pc => Bodies::Pc,
        Pair::Cs => Bodies::Cs,
        Pair::Sc => Bodies::Sc,
    };
    let defaults = CollisionRun::new(bodies, *lz, *ca, *z0, *dy, *dz, tier_of(*fidelity));
    Some(CollisionRun {
        dx: *dx,
        dx_end: *dx_end,
        sphere_radius: sphere_diameter_um.map_or(defaults.sphere_radius, |d| {
            0.5 * d / hemoflux_core::theory::input::defaults::A_UM
        }),
        orientation: *orientation,
        phase: *phase,
        settle_time: settle_time.unwrap_or(0.0),
        roughness: *roughness,
        ..defaults
    })
}

fn tier_of(fidelity: Fidelity) -> hemoflux_core::scene::Fidelity {
    use hemoflux_core::scene::Fidelity as Tier;
    match fidelity {
        Fidelity::Draft => Tier::Draft,
        Fidelity::Standard => Tier::Standard,
        Fidelity::Fine => Tier::Fine,
    }
}

/// The walls every scene of this process shares.
fn walls() -> &'static hemoflux_core::bim::wall::WallCache {
    static WALLS: std::sync::OnceLock<hemoflux_core::bim::wall::WallCache> =
        std::sync::OnceLock::new();
    WALLS.get_or_init(Default::default)
}

static LIFTS: std::sync::OnceLock<hemoflux_core::scene::collision::LiftCache> =
    std::sync::OnceLock::new();

/// Makes the collision jobs of this process keep the single-cell lift trajectories they subtract in
/// `dir` as well as in memory, shared with every process using the same directory
/// (`hemoflux_core::scene::lift_cache`). Call before the first job.
///
/// # Errors
/// The directory cannot be created, or a job has already used the cache.
pub fn use_cache_dir(dir: &std::path::Path) -> std::io::Result<()> {
    let cache = hemoflux_core::scene::collision::LiftCache::with_dir(dir)?;
    LIFTS
        .set(cache)
        .map_err(|_| std::io::Error::other("the lift cache is already in use"))
}

/// A report as a job's result, its trajectory once per time unit (every fourth sample, and the last)
/// to keep a result well under the request limit.
fn thinned_result(report: &impl Serialize) -> Result<Value, JobFailure> {
    let mut out = serde_json::to_value(report).map_err(|e| JobFailure {
        retryable: false,
        message: e.to_string(),
    })?;
    if let Some(t) = out.get_mut("trajectory").and_then(Value::as_array_mut) {
        let kept: Vec<Value> = t
            .iter()
            .enumerate()
            .filter(|(k, _)| k % 4 == 0 || *k + 1 == t.len())
            .map(|(_, v)| v.clone())
            .collect();
        *t = kept;
    }
    Ok(out)
}

/// Checks a job's output against what its kind promises and what the tables and studies read, before
/// it is stored: an object; for a collision, finite `delta_near_center`, `delta_near_wall`,
/// `z_final_near_center` and `z_final_near_wall`, the final heights inside the channel
/// (0 < z < `lz`); for a lift, `xi` and `alpha` finite or null (a run without a fit).
///
/// # Errors
/// The first field that is missing or wrong, as `output.KEY`.
pub fn check_output(spec: &JobSpec, output: &Value) -> Result<(), FieldError> {
    let Some(out) = output.as_object() else {
        return Err(FieldError::new("output", "must be a JSON object"));
    };
    let field = |key: &str| format!("output.{key}");
    match spec {
        JobSpec::Probe { .. } => Ok(()),
        JobSpec::Lift { .. } => {
            for key in ["xi", "alpha"] {
                match out.get(key) {
                    None | Some(Value::Null) => {}
                    Some(v) if v.as_f64().is_some_and(f64::is_finite) => {}
                    Some(v) => {
                        return Err(FieldError::new(
                            field(key),
                            format!("must be a finite number or null, got {v}"),
                        ))
                    }
                }
            }
            Ok(())
        }
        JobSpec::Collision { lz, .. } => {
            for key in [
                "delta_near_center",
                "delta_near_wall",
                "z_final_near_center",
                "z_final_near_wall",
            ] {
                let Some(x) = out
                    .get(key)
                    .and_then(Value::as_f64)
                    .filter(|x| x.is_finite())
                else {
                    return Err(FieldError::new(field(key), "must be a finite number"));
                };
                if key.starts_with("z_final") && !(x > 0.0 && x < *lz) {
                    return Err(FieldError::new(
                        field(key),
                        format!("{x} is not inside the channel (0, {lz})"),
                    ));
                }
            }
            Ok(())
        }
    }
}

/// Why a job did not produce a result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobFailure {
    /// Whether another attempt may succeed.
    pub retryable: bool,
    /// What happened.
    pub message: String,
}

/// Runs a job in this process: the one code path shared by `hemoflux run` and the worker.
pub fn execute(spec: &JobSpec) -> Result<Value, JobFailure> {
    match spec {
        JobSpec::Probe { crash: true, .. } => {
            eprintln!("probe job with crash = true: aborting this process");
            std::process::abort()
        }
        JobSpec::Probe { work, seed, .. } => {
            // x ← frac(x·φ + seed·1e-3): a fixed-point recurrence; its end value is deterministic.
            let steps = (work * 1e6).round() as u64;
            let golden = 0.5 * (1.0 + 5f64.sqrt());
            let mut x = (seed.abs() * 1e-3).fract();
            let mut sum = 0.0;
            for _ in 0..steps {
                x = (x * golden + seed.abs() * 1e-3 + 0.1).fract();
                sum += x;
            }
            Ok(
                serde_json::json!({ "value": x, "mean": if steps > 0 { sum / steps as f64 } else { 0.0 }, "steps": steps }),
            )
        }
        JobSpec::Lift { .. } => {
            use hemoflux_core::scene::lift::LiftError;
            let run = lift_run(spec).expect("a lift spec");
            let report = run.run(walls()).map_err(|e| JobFailure {
                // Every failure of the scene is deterministic: another attempt fails the same way.
                retryable: false,
                message: match e {
                    LiftError::Input { .. } => format!("invalid job: {e}"),
                    _ => e.to_string(),
                },
            })?;
            thinned_result(&report)
        }
        JobSpec::Collision { .. } => {
            use hemoflux_core::scene::collision::CollisionError;
            let run = collision_run(spec).expect("a collision spec");
            let report = run
                .run(walls(), LIFTS.get_or_init(Default::default))
                .map_err(|e| JobFailure {
                    retryable: false,
                    message: match e {
                        CollisionError::Input { .. } => format!("invalid job: {e}"),
                        _ => e.to_string(),
                    },
                })?;
            thinned_result(&report)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::RefusalKind;

    /// A draft collision sweep at L_z = 12, Ca = 1, δz = 2 over the `starts` given (z0 and δy as
    /// JSON members), with `extra` members appended.
    fn collision_sweep(pair: &str, starts: &str, extra: &str) -> SweepRequest {
        SweepRequest::from_json(
            format!(r#"{{"kind": "collision", "pair": "{pair}", "lz": 12, "ca": [1], {starts}, "dz": [2], "fidelity": "draft"{extra}}}"#)
                .as_bytes(),
        )
        .unwrap()
    }

    /// A start the scene does not run (a body in the wall, too near it, a pass that barely passes)
    /// is refused as such, so a study can leave it out; bodies starting inside each other are an
    /// invalid request whatever the start.
    #[test]
    fn refusals_say_whether_the_scene_does_not_run_the_start() {
        let kind =
            |starts: &str, extra: &str| collision_sweep("cc", starts, extra).expand().unwrap_err();
        let in_wall = kind(r#""z0": [2.5], "dy": [0]"#, "");
        assert_eq!(in_wall.kind, RefusalKind::StartNotRun, "{in_wall}");
        assert!(in_wall.field.starts_with("dz"), "{in_wall}");
        let refused = |body: &str| {
            SweepRequest::from_json(body.as_bytes())
                .unwrap()
                .expand()
                .unwrap_err()
        };
        let overlapping = refused(
            r#"{"kind": "collision", "pair": "cc", "lz": 12, "ca": [1], "z0": [4.5], "dy": [0], "dz": [0.3], "dx": 0.5, "fidelity": "draft"}"#,
        );
        assert_eq!(overlapping.kind, RefusalKind::Invalid, "{overlapping}");
        assert!(overlapping.reason.contains("overlapping"), "{overlapping}");
        let bad_ca = refused(
            r#"{"kind": "collision", "pair": "cc", "lz": 12, "ca": [-1], "z0": [4.5], "dy": [0], "dz": [2], "fidelity": "draft"}"#,
        );
        assert_eq!(bad_ca.kind, RefusalKind::Invalid, "{bad_ca}");
    }

    #[test]
    fn identity_ignores_formatting_and_key_order() {
        let a: JobSpec =
            serde_json::from_str(r#"{"kind":"probe","work":1,"seed":0.30000000000000004}"#)
                .unwrap();
        let b: JobSpec = serde_json::from_str(r#"{"seed":0.3,"work":1.0,"kind":"probe"}"#).unwrap();
        assert_eq!(a.id(), b.id());
        let c: JobSpec = serde_json::from_str(r#"{"kind":"probe","work":1,"seed":0.31}"#).unwrap();
        assert_ne!(a.id(), c.id());
        assert_eq!(a.id().len(), 64);
    }

    #[test]
    fn ranges_expand_inclusively() {
        let axis = Axis::Range {
            from: 1.0,
            to: 2.0,
            step: 0.25,
        };
        assert_eq!(axis.values("z0").unwrap(), vec![1.0, 1.25, 1.5, 1.75, 2.0]);
        assert!(Axis::Range {
            from: 1.0,
            to: 2.0,
            step: 0.0
        }
        .values("z0")
        .is_err());
    }

    /// A sweep with N phases runs every point at phases 0 to N − 1; phase 0 is the job without a
    /// phase (the identity it had before phases existed), and the jobs of N phases are among those
    /// of 2N. Each phase reaches the scene. Out of range, and a δx that leaves a cell pair no room
    /// for its start offsets, are refused naming `phases`; platelets take any δx.
    #[test]
    fn each_phase_is_a_job_and_the_phases_of_n_are_among_those_of_2n() {
        let sweep = |pair: &str, extra: &str| {
            collision_sweep(pair, r#""z0": [4.5], "dy": [0, 1]"#, extra).expand()
        };
        let one = sweep("cc", "").unwrap();
        let four = sweep("cc", r#", "phases": 4"#).unwrap();
        let eight = sweep("cc", r#", "phases": 8"#).unwrap();
        assert_eq!((one.len(), four.len(), eight.len()), (2, 8, 16));
        assert_eq!(four[0].id(), one[0].id());
        assert!(!four[0].canonical_json().contains("phase"));
        assert!(four[1].canonical_json().contains(r#""phase":1"#));
        let ids: std::collections::HashSet<String> = eight.iter().map(JobSpec::id).collect();
        assert!(four.iter().all(|j| ids.contains(&j.id())));
        assert_eq!(ids.len(), 16);
        let runs: Vec<_> = four.iter().map(|j| collision_run(j).unwrap()).collect();
        assert_eq!(
            runs.iter().map(|r| r.phase).collect::<Vec<_>>(),
            [0, 1, 2, 3, 0, 1, 2, 3]
        );
        assert_eq!(runs[3].release().dx, 8.0 + 6.0 * 0.75);
        for (pair, extra) in [
            ("cc", r#", "phases": 0"#),
            ("cc", r#", "phases": 65"#),
            ("cc", r#", "phases": 8, "dx": 9"#),
        ] {
            let e = sweep(pair, extra).unwrap_err();
            assert_eq!(e.field, "phases", "{extra}: {e:?}");
        }
        assert_eq!(sweep("pp", r#", "phases": 8, "dx": 14"#).unwrap().len(), 16);
        assert_eq!(sweep("cc", r#", "phases": 2, "dx": 9"#).unwrap().len(), 4);
    }

    /// A cell pair's continuation is part of its job: absent or 0 keeps the identity of the job
    /// without one, a budget is another job and reaches the scene; out of range, or on a pair with
    /// a platelet, it is refused at expansion naming `settle_time`, before anything is stored.
    #[test]
    fn a_continuation_budget_is_part_of_a_cell_pairs_identity() {
        let sweep = |pair: &str, extra: &str| {
            collision_sweep(pair, r#""z0": [4.5], "dy": [0]"#, extra).expand()
        };
        let plain = sweep("cc", "").unwrap();
        let zero = sweep("cc", r#", "settle_time": 0"#).unwrap();
        let long = sweep("cc", r#", "settle_time": 120"#).unwrap();
        assert_eq!(zero[0].id(), plain[0].id());
        assert!(!plain[0].canonical_json().contains("settle_time"));
        assert_ne!(long[0].id(), plain[0].id());
        assert_eq!(collision_run(&long[0]).unwrap().settle_time, 120.0);
        assert_eq!(collision_run(&plain[0]).unwrap().settle_time, 0.0);
        for (pair, extra) in [
            ("cc", r#", "settle_time": -1"#),
            ("cc", r#", "settle_time": 1001"#),
            ("cc", r#", "settle_time": 10"#),
            ("pp", r#", "settle_time": 60"#),
        ] {
            let e = sweep(pair, extra).unwrap_err();
            assert_eq!(e.field, "settle_time", "{pair} {extra}: {e:?}");
        }
    }

    /// A platelet pair's roughness is part of its job: absent keeps the identity of the smooth job,
    /// a height is another job and reaches the scene; out of (0, 0.1] a, or on a pair with a cell,
    /// it is refused at expansion naming `roughness`, before anything is stored.
    #[test]
    fn a_roughness_is_part_of_a_platelet_pairs_identity() {
        let sweep = |pair: &str, extra: &str| {
            collision_sweep(pair, r#""z0": [4.5], "dy": [0]"#, extra).expand()
        };
        let smooth = sweep("pp", "").unwrap();
        let rough = sweep("pp", r#", "roughness": 0.02"#).unwrap();
        assert!(!smooth[0].canonical_json().contains("roughness"));
        assert_ne!(rough[0].id(), smooth[0].id());
        assert_eq!(collision_run(&rough[0]).unwrap().roughness, Some(0.02));
        assert_eq!(collision_run(&smooth[0]).unwrap().roughness, None);
        for (pair, extra) in [
            ("pp", r#", "roughness": 0"#),
            ("pp", r#", "roughness": -0.01"#),
            ("pp", r#", "roughness": 0.5"#),
            ("cc", r#", "roughness": 0.02"#),
            ("cp", r#", "roughness": 0.02"#),
        ] {
            let e = sweep(pair, extra).unwrap_err();
            assert_eq!(e.field, "roughness", "{pair} {extra}: {e:?}");
        }
    }

    /// A job released rolling keeps the identity it had before the release was a field; a flat
    /// release is another job, reaches the scene, and admits a start the rolling cell is refused;
    /// platelet pairs, which have no cell, ignore it; a bad value is refused naming the field.
    #[test]
    fn the_release_orientation_is_part_of_a_cell_jobs_identity() {
        let sweep = |extra: &str| {
            SweepRequest::from_json(
                format!(r#"{{"kind": "lift", "lz": 12, "ca": [1], "z0": [1.2, 2], "fidelity": "draft"{extra}}}"#)
                    .as_bytes(),
            )
        };
        let bare: JobSpec =
            serde_json::from_str(r#"{"kind":"lift","lz":12,"ca":1,"z0":2,"fidelity":"draft"}"#)
                .unwrap();
        assert!(!bare.canonical_json().contains("orientation"));
        let rolling: JobSpec = serde_json::from_str(
            r#"{"kind":"lift","lz":12,"ca":1,"z0":2,"fidelity":"draft","orientation":"vorticity"}"#,
        )
        .unwrap();
        assert_eq!(rolling.id(), bare.id());
        // Edge-on, the cell at z0 = 1.2 would reach into the wall; lying flat it starts there.
        let refused = sweep("").unwrap().expand().unwrap_err();
        assert_eq!(refused.field, "z0[0]", "{refused:?}");
        let flat = sweep(r#", "orientation": "wall-normal""#)
            .unwrap()
            .expand()
            .unwrap();
        assert_eq!(flat.len(), 2);
        assert_ne!(flat[1].id(), bare.id());
        assert!(flat[1]
            .canonical_json()
            .contains(r#""orientation":"wall-normal""#));
        let run = lift_run(&flat[0]).unwrap();
        assert_eq!(run.orientation, Orientation::WallNormal);
        assert!(run.validate().is_ok());
        let bad = sweep(r#", "orientation": "sideways""#).unwrap_err();
        assert_eq!(bad.field, "orientation", "{bad:?}");
        // Cells of a collision are released as asked, platelets are the same job either way.
        let pairs = |pair: &str, extra: &str| {
            collision_sweep(pair, r#""z0": [4], "dy": [0]"#, extra)
                .expand()
                .unwrap()
        };
        let flat = r#", "orientation": "wall-normal""#;
        assert_ne!(pairs("cc", flat)[0].id(), pairs("cc", "")[0].id());
        let cc = collision_run(&pairs("cc", flat)[0]).unwrap();
        assert_eq!(cc.orientation, Orientation::WallNormal);
        assert_eq!(pairs("pp", flat), pairs("pp", ""));
    }

    #[test]
    fn probe_is_deterministic() {
        let s = JobSpec::Probe {
            work: 0.01,
            seed: 3.0,
            crash: false,
        };
        assert_eq!(execute(&s).unwrap(), execute(&s).unwrap());
    }
}
