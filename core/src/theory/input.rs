//! The theory's input, as serde types, with every default in [`defaults`] and a [`TheoryInput::validate`]
//! that names the offending field. Lengths are in units of a (the RBC volume-equivalent radius,
//! 2.82 µm), rates in units of the characteristic wall shear rate γ̇c, velocities in γ̇c a.
//!
//! The file format is documented for users in `docs/theory-input.md`.

use serde::{Deserialize, Deserializer, Serialize};

use super::error::TheoryError;
use super::stated::InputUncertainty;
use super::table::{validate_axis, DeltaTable};

/// Every default of the theory input, in one place.
pub mod defaults {
    /// Galerkin element size in a (seed §II.B: 1/16 of the cell radius).
    pub const ELEMENT_SIZE: f64 = 1.0 / 16.0;
    /// Step of the midpoint rules over b, δy and δz, in a (seed §II.B: 0.05 a).
    pub const INTEGRATION_STEP: f64 = 0.05;
    /// Collision cutoff R in a: Δ = 0 for δy or δz beyond it (seed §III.B).
    pub const CUTOFF: f64 = 3.0;
    /// Half the z-extent of an RBC, in a, subtracted from the first peak to give the cell-free layer:
    /// half the maximum thickness (2.57 µm) of the Evans–Fung rest shape, 1.285 µm / 2.82 µm.
    pub const CELL_HALF_EXTENT: f64 = 1.285 / 2.82;
    /// Capillary number Ca = µ γ̇c a / Es.
    pub const CA: f64 = 1.0;
    /// Membrane shear modulus Es in µN/m (docs/design.md "Defaults").
    pub const SHEAR_MODULUS_UN_PER_M: f64 = 6.8;
    /// Plasma viscosity µ in mPa·s.
    pub const VISCOSITY_MPA_S: f64 = 1.2;
    /// Temperature in K for the Brownian diffusivity; 298.15 K reproduces the seed's
    /// D_B = 3.6e-11 m²/s for a 10 nm sphere.
    pub const TEMPERATURE_K: f64 = 298.15;
    /// RBC volume-equivalent radius a in µm.
    pub const A_UM: f64 = 2.82;
    /// Mean platelet volume fraction (physiological: 2–4·10⁸ platelets/mL of ≈ 7.5 fL each).
    pub const PLATELET_VOLUME_FRACTION: f64 = 0.002;
    /// Platelet diameter in µm (seed §II.C).
    pub const PLATELET_DIAMETER_UM: f64 = 2.8;
    /// Platelet thickness in µm (seed §II.C).
    pub const PLATELET_THICKNESS_UM: f64 = 0.7;
    /// Mean sphere volume fraction (trace; only the shape of its profile is reported).
    pub const SPHERE_VOLUME_FRACTION: f64 = 1e-3;
    /// Width in nm of the near-wall band over which the trace concentration is averaged
    /// (the reactive distance of seed §IV.B).
    pub const WALL_BAND_NM: f64 = 200.0;
    /// Newton tolerance on the max-norm of the scaled residual.
    pub const NEWTON_TOLERANCE: f64 = 1e-10;
    /// Newton iteration limit.
    pub const NEWTON_MAX_ITERATIONS: usize = 100;
    /// Largest admissible center-of-mass volume fraction.
    pub const MAX_PACKING: f64 = 1.0;
}

/// Which background flow the suspension sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlowKind {
    /// Pressure-driven flow between walls at z = 0 and z = Lz: γ̇0(z) = |1 − 2z/Lz|.
    #[default]
    Poiseuille,
    /// Wall-bounded simple shear (plane Couette) between the same walls: γ̇0 = 1 (seed Fig. 15).
    Shear,
}

/// The RBC lift velocity u_lift(z) in units of γ̇c a, z being the distance from the nearer wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LiftLaw {
    /// Seed eq. (12): u_lift = ξ γ̇0(z) / z^α. In shear flow the two walls' lifts superpose:
    /// u_lift = ξ (z^−α − (Lz − z)^−α).
    PowerLaw {
        /// ξ (seed Table I: 0.069 at Lz = 12, Ca = 1).
        xi: f64,
        /// α (seed Table I: 1.3 at Lz = 12, Ca = 1).
        alpha: f64,
    },
    /// u_lift sampled at increasing z on the half channel, linearly interpolated, held at the end
    /// values beyond them, and mirrored antisymmetrically about the centerline.
    Tabulated {
        /// Positions in a, strictly increasing.
        z: Vec<f64>,
        /// Lift velocity in γ̇c a at each position.
        u: Vec<f64>,
    },
}

/// The mean streamwise velocity of the bodies, for the relative velocity δu0 of a colliding pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityProfile {
    /// Positions in a on the half channel, strictly increasing; mirrored about the centerline.
    pub z: Vec<f64>,
    /// Velocity in γ̇c a at each position.
    pub u: Vec<f64>,
}

/// The nonlocal shear-rate correction κ of seed §II.B: γ̇ = γ̇0 + κγ̇c/2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kappa {
    /// ε = 2a/H (the seed's choice).
    Epsilon,
    /// ε² (the seed's Fig. 11 example of too weak a correction).
    EpsilonSquared,
    /// A number ≥ 0.
    Value(f64),
}

impl Serialize for Kappa {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Kappa::Epsilon => s.serialize_str("epsilon"),
            Kappa::EpsilonSquared => s.serialize_str("epsilon_squared"),
            Kappa::Value(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for Kappa {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr {
            Number(f64),
            Name(String),
        }
        match Repr::deserialize(d)? {
            Repr::Number(v) => Ok(Kappa::Value(v)),
            Repr::Name(s) if s == "epsilon" => Ok(Kappa::Epsilon),
            Repr::Name(s) if s == "epsilon_squared" => Ok(Kappa::EpsilonSquared),
            Repr::Name(s) => Err(serde::de::Error::custom(format!(
                "kappa: expected a number, \"epsilon\" or \"epsilon_squared\", found \"{s}\""
            ))),
        }
    }
}

/// The cc, cp and pp displacement tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tables {
    /// Cell–cell: displacements of the near-center and near-wall cell.
    pub cc: DeltaTable,
    /// Cell–trace: displacements of the trace body (platelet or sphere) when it is the near-center body
    /// (its RBC partner nearer the wall) and when it is the near-wall body. Needed with a trace species.
    #[serde(default)]
    pub cp: Option<DeltaTable>,
    /// Platelet–platelet: needed with a platelet trace species.
    #[serde(default)]
    pub pp: Option<DeltaTable>,
}

/// A dilute species solved on the fixed RBC profile (seed eq. 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "species", rename_all = "snake_case", deny_unknown_fields)]
pub enum Trace {
    /// Rigid oblate platelets: F_CP + F_PP, and (unless `brownian` is false) the Stokes–Einstein
    /// diffusivity of the volume-equivalent sphere.
    Platelet {
        /// Mean platelet volume fraction over the channel. Default 0.002.
        #[serde(default = "default_platelet_fraction")]
        volume_fraction: f64,
        /// Diameter in µm. Default 2.8.
        #[serde(default = "default_platelet_diameter")]
        diameter_um: f64,
        /// Thickness in µm. Default 0.7; its half is the closest approach of a center to the wall.
        #[serde(default = "default_platelet_thickness")]
        thickness_um: f64,
        /// Whether platelets diffuse by Brownian motion. Default true. The seed drops it (Pe > 10⁴), but
        /// in this model a species that neither lifts nor diffuses is pushed into a layer of zero
        /// thickness at the wall (no partner below it can kick it back up), which no mesh resolves; its
        /// small diffusivity sets the thickness of that layer.
        #[serde(default = "default_true")]
        brownian: bool,
    },
    /// Rigid spheres: F_CS from the cp table, no self-collisions, Brownian diffusivity
    /// D_B = kT/(6πµr) in units of a²γ̇c.
    Sphere {
        /// Diameter in µm.
        diameter_um: f64,
    },
}

fn default_true() -> bool {
    true
}
fn default_platelet_fraction() -> f64 {
    defaults::PLATELET_VOLUME_FRACTION
}
fn default_platelet_diameter() -> f64 {
    defaults::PLATELET_DIAMETER_UM
}
fn default_platelet_thickness() -> f64 {
    defaults::PLATELET_THICKNESS_UM
}

/// Physical scales, used for the Brownian diffusivity of spheres and for reporting in µm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// Capillary number Ca = µγ̇c a/Es. Default 1.
    pub ca: f64,
    /// Membrane shear modulus Es in µN/m. Default 6.8.
    pub shear_modulus_un_per_m: f64,
    /// Plasma viscosity µ in mPa·s. Default 1.2.
    pub viscosity_mpa_s: f64,
    /// Temperature in K. Default 298.15.
    pub temperature_k: f64,
    /// The length unit a in µm. Default 2.82.
    pub a_um: f64,
}

impl Default for Physics {
    fn default() -> Self {
        Physics {
            ca: defaults::CA,
            shear_modulus_un_per_m: defaults::SHEAR_MODULUS_UN_PER_M,
            viscosity_mpa_s: defaults::VISCOSITY_MPA_S,
            temperature_k: defaults::TEMPERATURE_K,
            a_um: defaults::A_UM,
        }
    }
}

impl Physics {
    /// The characteristic shear rate γ̇c = Ca·Es/(µa) in 1/s.
    pub fn shear_rate_per_s(&self) -> f64 {
        self.ca * self.shear_modulus_un_per_m * 1e-6
            / (self.viscosity_mpa_s * 1e-3 * self.a_um * 1e-6)
    }

    /// Stokes–Einstein diffusivity kT/(6πµr) of a sphere of the given diameter, in m²/s.
    pub fn brownian_diffusivity_m2_per_s(&self, diameter_um: f64) -> f64 {
        const BOLTZMANN: f64 = 1.380_649e-23;
        let r = 0.5 * diameter_um * 1e-6;
        BOLTZMANN * self.temperature_k
            / (6.0 * std::f64::consts::PI * self.viscosity_mpa_s * 1e-3 * r)
    }

    /// The same diffusivity made dimensionless with a²γ̇c.
    pub fn brownian_diffusivity(&self, diameter_um: f64) -> f64 {
        let a = self.a_um * 1e-6;
        self.brownian_diffusivity_m2_per_s(diameter_um) / (a * a * self.shear_rate_per_s())
    }
}

/// Newton's stopping rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NewtonOptions {
    /// Tolerance on the max-norm of the scaled residual. Default 1e-10.
    pub tolerance: f64,
    /// Iteration limit. Default 100.
    pub max_iterations: usize,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tolerance: defaults::NEWTON_TOLERANCE,
            max_iterations: defaults::NEWTON_MAX_ITERATIONS,
        }
    }
}

/// Everything one theory solve needs. See `docs/theory-input.md` for the file format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TheoryInput {
    /// Channel height Lz in a (12 for H = 33.8 µm, 17.73 for H = 50 µm). Required.
    pub lz: f64,
    /// Background flow. Default `poiseuille`.
    #[serde(default)]
    pub flow: FlowKind,
    /// RBC lift law. Required.
    pub lift: LiftLaw,
    /// Displacement tables. `cc` is required; `cp` with a trace species; `pp` with platelets.
    pub tables: Tables,
    /// Body velocity profile for δu0. Default: the undisturbed flow (parabolic z(Lz − z)/Lz, or z in
    /// shear).
    #[serde(default)]
    pub velocity: Option<VelocityProfile>,
    /// Nonlocal shear correction κ. Default ε = 2/Lz in Poiseuille flow; 0 in shear flow, whose local
    /// shear rate never vanishes.
    #[serde(default)]
    pub kappa: Option<Kappa>,
    /// Dimensionless multibody diffusivity D̄ (D = D̄ a² γ̇(z)). Default 0.
    #[serde(default)]
    pub d_bar: f64,
    /// Hematocrit: the channel-mean RBC volume fraction, in (0, 1). May instead be given on the
    /// command line.
    #[serde(default)]
    pub ht: Option<f64>,
    /// Galerkin element size in a. Default 1/16.
    #[serde(default = "default_element_size")]
    pub element_size: f64,
    /// Midpoint-rule step for the b, δy, δz integrals, in a. Default 0.05.
    #[serde(default = "default_integration_step")]
    pub integration_step: f64,
    /// Collision cutoff R in a. Default 3.
    #[serde(default = "default_cutoff")]
    pub cutoff: f64,
    /// Half the z-extent of a cell in a, for the cell-free layer. Default 0.4557 (1.285 µm).
    #[serde(default = "default_cell_half_extent")]
    pub cell_half_extent: f64,
    /// Optional trace species.
    #[serde(default)]
    pub trace: Option<Trace>,
    /// Physical scales.
    #[serde(default)]
    pub physics: Physics,
    /// Newton's stopping rule.
    #[serde(default)]
    pub newton: NewtonOptions,
    /// What the lift law and the tables are uncertain by, for `hemoflux profile --uncertainty`
    /// ([`super::uncertainty`]). A plain solve does not read it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<InputUncertainty>,
}

fn default_element_size() -> f64 {
    defaults::ELEMENT_SIZE
}
fn default_integration_step() -> f64 {
    defaults::INTEGRATION_STEP
}
fn default_cutoff() -> f64 {
    defaults::CUTOFF
}
fn default_cell_half_extent() -> f64 {
    defaults::CELL_HALF_EXTENT
}

fn finite(field: &str, v: f64) -> Result<f64, TheoryError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(TheoryError::invalid(field, "must be a finite number"))
    }
}

fn positive(field: &str, v: f64) -> Result<f64, TheoryError> {
    if finite(field, v)? > 0.0 {
        Ok(v)
    } else {
        Err(TheoryError::invalid(field, format!("must be > 0, got {v}")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<f64, TheoryError> {
    if finite(field, v)? >= 0.0 {
        Ok(v)
    } else {
        Err(TheoryError::invalid(field, format!("must be ≥ 0, got {v}")))
    }
}

/// Checks a sampled curve (strictly increasing, finite abscissae; finite values of the same length).
pub(crate) fn validate_samples(field: &str, z: &[f64], u: &[f64]) -> Result<(), TheoryError> {
    validate_axis(&format!("{field}.z"), z)?;
    if u.len() != z.len() {
        return Err(TheoryError::invalid(
            format!("{field}.u"),
            format!("has {} values for {} positions", u.len(), z.len()),
        ));
    }
    for (k, &v) in u.iter().enumerate() {
        finite(&format!("{field}.u[{k}]"), v)?;
    }
    Ok(())
}

impl TheoryInput {
    /// Parses an input file's text. Errors name the field by its path (`tables.cc.near_center[0][1][2]`).
    /// NaN and ±Infinity tokens, which JSON lacks but Python's `json` writes, are reported as non-finite
    /// numbers at their field rather than as a syntax error.
    pub fn from_json(text: &str) -> Result<Self, TheoryError> {
        let cleaned = nan_tokens_to_null(text);
        let de = &mut serde_json::Deserializer::from_str(&cleaned);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner().to_string();
            let reason = if inner.starts_with("invalid type: null") {
                "not a finite number (NaN, Infinity or null)".to_string()
            } else {
                inner.clone()
            };
            let field = match (path.as_str(), field_of_serde_error(&inner)) {
                ("." | "?", Some(f)) => f,
                ("." | "?", None) => "input".to_string(),
                (p, Some(f)) if inner.starts_with("missing field") => format!("{p}.{f}"),
                (p, _) => p.to_string(),
            };
            TheoryError::invalid(field, reason)
        })
    }

    /// The hematocrit to solve for: the argument if given, else the input's `ht`.
    pub fn hematocrit(&self, override_ht: Option<f64>) -> Result<f64, TheoryError> {
        let ht = override_ht.or(self.ht).ok_or_else(|| {
            TheoryError::invalid("ht", "required (in the input file or with --ht)")
        })?;
        validate_ht(ht)?;
        Ok(ht)
    }

    /// The value of κ this input asks for (see [`TheoryInput::kappa`] for the default).
    pub fn kappa_value(&self) -> f64 {
        let eps = 2.0 / self.lz;
        match (self.kappa, self.flow) {
            (Some(Kappa::Epsilon), _) => eps,
            (Some(Kappa::EpsilonSquared), _) => eps * eps,
            (Some(Kappa::Value(v)), _) => v,
            (None, FlowKind::Poiseuille) => eps,
            (None, FlowKind::Shear) => 0.0,
        }
    }

    /// Checks every field; the first problem found is returned with its field path.
    pub fn validate(&self) -> Result<(), TheoryError> {
        positive("lz", self.lz)?;
        positive("element_size", self.element_size)?;
        positive("integration_step", self.integration_step)?;
        positive("cutoff", self.cutoff)?;
        non_negative("cell_half_extent", self.cell_half_extent)?;
        non_negative("d_bar", self.d_bar)?;
        non_negative("kappa", self.kappa_value())?;
        if let Some(ht) = self.ht {
            validate_ht(ht)?;
        }
        let half = 0.5 * self.lz;
        if self.element_size > 0.25 * half {
            return Err(TheoryError::invalid(
                "element_size",
                format!(
                    "{} leaves fewer than 4 elements on the half channel {half}",
                    self.element_size
                ),
            ));
        }
        if self.cell_half_extent >= half {
            return Err(TheoryError::invalid(
                "cell_half_extent",
                "must be smaller than Lz/2",
            ));
        }
        match &self.lift {
            LiftLaw::PowerLaw { xi, alpha } => {
                non_negative("lift.xi", *xi)?;
                positive("lift.alpha", *alpha)?;
            }
            LiftLaw::Tabulated { z, u } => {
                validate_samples("lift", z, u)?;
                if z[0] < 0.0 {
                    return Err(TheoryError::invalid("lift.z[0]", "positions must be ≥ 0"));
                }
            }
        }
        if let Some(v) = &self.velocity {
            validate_samples("velocity", &v.z, &v.u)?;
        }
        self.tables.cc.validate("tables.cc")?;
        if let Some(t) = &self.tables.cp {
            t.validate("tables.cp")?;
        }
        if let Some(t) = &self.tables.pp {
            t.validate("tables.pp")?;
        }
        self.validate_physics()?;
        if let Some(trace) = &self.trace {
            self.validate_trace(trace, half)?;
        }
        positive("newton.tolerance", self.newton.tolerance)?;
        if self.newton.max_iterations == 0 {
            return Err(TheoryError::invalid("newton.max_iterations", "must be ≥ 1"));
        }
        if let Some(u) = &self.uncertainty {
            self.validate_uncertainty(u)?;
        }
        Ok(())
    }

    /// The stated uncertainties checked against this input; errors name the field
    /// (`uncertainty.tables.cc.near_wall[2][0][1]`).
    fn validate_uncertainty(&self, u: &InputUncertainty) -> Result<(), TheoryError> {
        if let Some(c) = u.lift_covariance {
            let field = "uncertainty.lift_covariance";
            match self.lift {
                LiftLaw::PowerLaw { xi, .. } if xi > 0.0 => {}
                LiftLaw::PowerLaw { .. } => {
                    return Err(TheoryError::invalid(
                        field,
                        "is of (ln ξ, α) and needs lift.xi > 0",
                    ))
                }
                LiftLaw::Tabulated { .. } => {
                    return Err(TheoryError::invalid(
                        field,
                        "applies to a power-law lift only (lift.kind = \"power_law\")",
                    ))
                }
            }
            if !c.iter().flatten().all(|x| x.is_finite()) {
                return Err(TheoryError::invalid(field, "must hold finite numbers"));
            }
            let scale = c[0][0].abs().max(c[1][1].abs()).max(f64::MIN_POSITIVE);
            if (c[0][1] - c[1][0]).abs() > 1e-12 * scale {
                return Err(TheoryError::invalid(field, "must be symmetric"));
            }
            let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
            if c[0][0] < 0.0 || c[1][1] < 0.0 || det < -1e-12 * c[0][0] * c[1][1] {
                return Err(TheoryError::invalid(
                    field,
                    format!(
                        "must be positive semi-definite (variances {:e}, {:e}, determinant {det:e})",
                        c[0][0], c[1][1]
                    ),
                ));
            }
        }
        for (name, sigmas, table) in [
            ("cc", &u.tables.cc, Some(&self.tables.cc)),
            ("cp", &u.tables.cp, self.tables.cp.as_ref()),
            ("pp", &u.tables.pp, self.tables.pp.as_ref()),
        ] {
            let field = format!("uncertainty.tables.{name}");
            match (sigmas, table) {
                (None, _) => {}
                (Some(_), None) => {
                    return Err(TheoryError::invalid(
                        field,
                        format!("the input has no table tables.{name}"),
                    ))
                }
                (Some(s), Some(t)) => super::stated::check_sigmas(&field, s, t)?,
            }
        }
        Ok(())
    }

    fn validate_physics(&self) -> Result<(), TheoryError> {
        positive("physics.ca", self.physics.ca)?;
        positive(
            "physics.shear_modulus_un_per_m",
            self.physics.shear_modulus_un_per_m,
        )?;
        positive("physics.viscosity_mpa_s", self.physics.viscosity_mpa_s)?;
        positive("physics.temperature_k", self.physics.temperature_k)?;
        positive("physics.a_um", self.physics.a_um)?;
        Ok(())
    }

    fn validate_trace(&self, trace: &Trace, half: f64) -> Result<(), TheoryError> {
        if self.tables.cp.is_none() {
            return Err(TheoryError::invalid(
                "tables.cp",
                "required with a trace species",
            ));
        }
        match trace {
            Trace::Platelet {
                volume_fraction,
                diameter_um,
                thickness_um,
                ..
            } => {
                positive("trace.volume_fraction", *volume_fraction)?;
                if *volume_fraction >= 0.1 {
                    return Err(TheoryError::invalid(
                        "trace.volume_fraction",
                        "a trace species must be dilute (< 0.1)",
                    ));
                }
                positive("trace.diameter_um", *diameter_um)?;
                positive("trace.thickness_um", *thickness_um)?;
                if self.tables.pp.is_none() {
                    return Err(TheoryError::invalid(
                        "tables.pp",
                        "required with a platelet trace species",
                    ));
                }
            }
            Trace::Sphere { diameter_um } => {
                positive("trace.diameter_um", *diameter_um)?;
            }
        }
        if self.trace_min_center(trace) >= half - 4.0 * self.element_size {
            return Err(TheoryError::invalid(
                "trace",
                "the trace body is too large for the channel",
            ));
        }
        Ok(())
    }

    /// Closest approach of a trace body's center to the wall, in a.
    pub fn trace_min_center(&self, trace: &Trace) -> f64 {
        match trace {
            Trace::Platelet { thickness_um, .. } => 0.5 * thickness_um / self.physics.a_um,
            Trace::Sphere { diameter_um } => 0.5 * diameter_um / self.physics.a_um,
        }
    }
}

/// Checks a hematocrit value.
pub fn validate_ht(ht: f64) -> Result<(), TheoryError> {
    if !(ht.is_finite() && ht > 0.0 && ht < 1.0) {
        return Err(TheoryError::invalid(
            "ht",
            format!("must lie in (0, 1), got {ht}"),
        ));
    }
    Ok(())
}

/// Replaces bare `NaN`, `Infinity` and `-Infinity` tokens outside strings by `null`.
fn nan_tokens_to_null(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            out.push(c);
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        } else {
            let token = ["-Infinity", "Infinity", "NaN"]
                .into_iter()
                .find(|t| rest.starts_with(t));
            if let Some(t) = token {
                out.push_str("null");
                rest = &rest[t.len()..];
                continue;
            }
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

/// Pulls the field name out of a serde_json message ("missing field `lz`", "unknown field `foo`").
fn field_of_serde_error(msg: &str) -> Option<String> {
    let start = msg.find('`')?;
    let len = msg[start + 1..].find('`')?;
    Some(msg[start + 1..start + 1 + len].to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::synthetic;

    #[test]
    fn inputs_round_trip_through_json() {
        for kappa in [
            Some(Kappa::Epsilon),
            Some(Kappa::EpsilonSquared),
            Some(Kappa::Value(0.3)),
            None,
        ] {
            let mut input = synthetic::input(12.0, FlowKind::Shear, Some(synthetic::platelet()));
            input.kappa = kappa;
            let text = serde_json::to_string(&input).unwrap();
            let back = TheoryInput::from_json(&text).unwrap();
            assert_eq!(back, input);
            assert_eq!(back.kappa_value(), input.kappa_value());
        }
    }

    #[test]
    fn parse_errors_name_the_field() {
        let e = TheoryInput::from_json("{\"lz\": 12, \"lift\": ").unwrap_err();
        assert!(
            matches!(e, TheoryError::InvalidInput { ref field, .. } if field == "lift"),
            "{e}"
        );
        let e = TheoryInput::from_json(r#"{"lz": 12, "kappa": "epsilon_cubed"}"#).unwrap_err();
        assert!(
            matches!(e, TheoryError::InvalidInput { ref field, .. } if field == "kappa"),
            "{e}"
        );
    }
}
