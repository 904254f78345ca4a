//! `hemoflux run lift` and `hemoflux run collision`: the scenes run locally, with the tier's
//! parameters or overrides of them for convergence studies.

use std::path::Path;

use hemoflux_core::bim::wall::WallCache;
use hemoflux_core::scene::{Fidelity, Tier};

use crate::{bad, io_failure, print_pretty_json, profile_output, Failure};

/// Overrides of a tier's parameters.
#[derive(Debug, clap::Args)]
pub(crate) struct TierArgs {
    /// Fidelity tier: draft, standard or fine (docs/lift.md).
    #[arg(long, default_value = "standard")]
    fidelity: String,
    /// Largest time step replacing the tier's, in 1/γ̇c.
    #[arg(long)]
    dt: Option<f64>,
    /// Mesh level replacing the tier's.
    #[arg(long)]
    level: Option<u32>,
    /// Wall spacing replacing the tier's, in a.
    #[arg(long)]
    wall_spacing: Option<f64>,
    /// Ewald tolerance replacing the tier's.
    #[arg(long)]
    tolerance: Option<f64>,
    /// Bending discretization replacing the tier's: fit or cotangent (docs/membrane.md).
    #[arg(long)]
    bending: Option<String>,
}

impl TierArgs {
    fn tier(&self) -> Result<(Fidelity, Tier), Failure> {
        let fidelity = Fidelity::parse(&self.fidelity).ok_or_else(|| {
            bad(format!(
                "fidelity: {:?} is not one of draft, standard, fine",
                self.fidelity
            ))
        })?;
        let mut tier = fidelity.tier();
        tier.dt = self.dt.unwrap_or(tier.dt);
        tier.level = self.level.unwrap_or(tier.level);
        tier.wall_spacing = self.wall_spacing.unwrap_or(tier.wall_spacing);
        tier.tolerance = self.tolerance.unwrap_or(tier.tolerance);
        if let Some(b) = &self.bending {
            use hemoflux_core::bim::cell::BendingMethod;
            tier.bending = match b.as_str() {
                "fit" => BendingMethod::Fit,
                "cotangent" => BendingMethod::Cotangent,
                other => {
                    return Err(bad(format!(
                        "bending: {other:?} is not one of fit, cotangent"
                    )))
                }
            };
        }
        Ok((fidelity, tier))
    }
}

/// The scene inputs of `hemoflux run lift`.
#[derive(Debug, clap::Args)]
pub(crate) struct LiftArgs {
    /// Channel height L_z, in a (12: 33.8 µm; 17.73: 50 µm).
    #[arg(long)]
    lz: f64,
    /// Capillary number µγ̇c a/Es.
    #[arg(long)]
    ca: f64,
    /// Initial centroid height, in a.
    #[arg(long)]
    z0: f64,
    /// Orientation at release: vorticity (symmetry axis along y) or wall-normal (lying flat).
    #[arg(long, default_value = "vorticity")]
    orientation: String,
    /// Stop at this t* (seed eq. 11).
    #[arg(long, default_value_t = 400.0)]
    t_star_max: f64,
    /// Stop when the centroid reaches this height (default L_z/2 − 1/2).
    #[arg(long)]
    z_stop: Option<f64>,
    /// Fit the lift law only below this height (default: the whole trajectory).
    #[arg(long)]
    fit_z_max: Option<f64>,
    #[command(flatten)]
    tier: TierArgs,
}

/// A scene's error: exit code 2 for bad input (nothing ran), 1 otherwise.
fn scene_failure(input: bool, e: impl std::fmt::Display) -> Failure {
    Failure {
        code: if input { 2 } else { 1 },
        message: e.to_string(),
    }
}

/// With `out`, writes trajectory.csv (`header`, then `rows`), the report without its trajectory
/// as summary.json and the `extra` file into it, all or none; with `json`, prints the report and
/// returns true.
fn write_outputs(
    out: Option<&Path>,
    header: &str,
    rows: impl Iterator<Item = String>,
    report: &impl serde::Serialize,
    inputs: serde_json::Value,
    json: bool,
    extra: Option<(&str, String)>,
) -> Result<bool, Failure> {
    if let Some(dir) = out {
        let failure = |e: serde_json::Error| Failure {
            code: 1,
            message: e.to_string(),
        };
        let mut csv = format!("{header}\n");
        for row in rows {
            csv.push_str(&row);
            csv.push('\n');
        }
        let mut summary = serde_json::to_value(report).map_err(failure)?;
        if let Some(m) = summary.as_object_mut() {
            m.remove("trajectory");
            m.insert("inputs".into(), inputs);
        }
        let text = serde_json::to_string_pretty(&summary).map_err(failure)? + "\n";
        let mut files = vec![("trajectory.csv", csv), ("summary.json", text)];
        files.extend(extra);
        profile_output::write_files_atomically(dir, &files).map_err(|e| io_failure(dir, e))?;
    }
    if json {
        print_pretty_json(report)?;
    }
    Ok(json)
}

/// A cell's release orientation from its command-line name, the enum's own serialized name.
fn orientation(name: &str) -> Result<hemoflux_core::scene::lift::Orientation, Failure> {
    serde_json::from_value(serde_json::Value::String(name.to_owned())).map_err(|_| {
        bad(format!(
            "orientation: {name:?} is not one of vorticity, wall-normal"
        ))
    })
}

pub(crate) fn lift(a: LiftArgs, out: Option<&Path>, json: bool) -> Result<(), Failure> {
    use hemoflux_core::scene::lift::{LiftError, LiftRun};
    let (fidelity, tier) = a.tier.tier()?;
    let orientation = orientation(&a.orientation)?;
    let run = LiftRun {
        orientation,
        t_star_max: a.t_star_max,
        z_stop: a.z_stop,
        fit_z_max: a.fit_z_max,
        tier,
        ..LiftRun::new(a.lz, a.ca, a.z0, fidelity)
    };
    // A progress line on stderr at every tenth of the t* budget.
    let next = std::cell::Cell::new(0.1 * run.t_star_max);
    let progress = |s: &hemoflux_core::scene::lift::LiftSample| {
        if s.t_star >= next.get() {
            eprintln!(
                "t* {:.1} / {}: z {:.4}, gap {:.3}, ΔA/A {:+.2e}",
                s.t_star, run.t_star_max, s.z, s.gap, s.area_change
            );
            next.set(next.get() + 0.1 * run.t_star_max);
        }
    };
    let report = run
        .run_with_progress(&WallCache::new(), &progress)
        .map_err(|e| scene_failure(matches!(e, LiftError::Input { .. }), e))?;
    let rows = report.trajectory.iter().map(|s| {
        format!(
            "{},{},{},{},{:e},{:e},{},{}",
            s.t, s.t_star, s.z, s.gap, s.area_change, s.volume_change, s.extent_y, s.extent_z
        )
    });
    let header = "t,t_star,z,gap,area_change,volume_change,extent_y,extent_z";
    let inputs = serde_json::json!({
        "lz": run.lz, "ca": run.ca, "z0": run.z0, "orientation": run.orientation,
        "fidelity": a.tier.fidelity, "t_star_max": run.t_star_max,
    });
    let samples: Vec<(f64, f64)> = report.trajectory.iter().map(|s| (s.t_star, s.z)).collect();
    let title = format!(
        "hemoflux run lift: L_z = {} a, Ca = {}, z0 = {} a, {} tier",
        run.lz, run.ca, run.z0, a.tier.fidelity
    );
    let law = report.xi.zip(report.alpha);
    let svg = profile_output::lift_svg(
        &title,
        &samples,
        law,
        hemoflux_core::scene::lift::FIT_SKIP_T_STAR,
    );
    if write_outputs(
        out,
        header,
        rows,
        &report,
        inputs,
        json,
        Some(("lift.svg", svg)),
    )? {
        return Ok(());
    }
    let show = |v: Option<f64>| v.map_or("none".to_string(), |x| format!("{x:.4}"));
    println!(
        "xi {}\nalpha {}\nz_final {:.4}\nt_star_final {:.3}\nsteps {}\nseconds {:.1}\narea_drift {:.3e}\nvolume_drift {:.3e}",
        show(report.xi), show(report.alpha), report.z_final, report.t_star_final, report.steps, report.seconds, report.area_drift, report.volume_drift
    );
    println!(
        "(stopped by {:?} at t = {:.2}; dt {:.3e}, smallest {:.3e}, {} steps rejected; fit rms {} a, ξ–α correlation {}; smallest gap {:.3} a; {} vertices, {} wall nodes; step estimate / h_min {:.1e})",
        report.stop, report.t_final, report.dt, report.min_dt, report.rejected_steps, show(report.fit_rms), show(report.fit_xi_alpha_correlation), report.min_gap, report.vertices, report.wall_nodes, report.max_step_estimate
    );
    Ok(())
}

/// A sphere's radius in a from its diameter in µm.
fn sphere_radius(diameter_um: f64) -> f64 {
    0.5 * diameter_um / hemoflux_core::theory::input::defaults::A_UM
}

/// The scene inputs of `hemoflux run collision`.
#[derive(Debug, clap::Args)]
pub(crate) struct CollisionArgs {
    /// The bodies, near-center first: cc (two red blood cells), pp (two rigid platelets; --ca plays no part), cp (a platelet near the center, a cell nearer the wall), pc (the reverse), cs (a rigid sphere near the center, a cell nearer the wall) or sc (the reverse).
    #[arg(long)]
    pair: String,
    /// Channel height L_z, in a.
    #[arg(long)]
    lz: f64,
    /// Capillary number µγ̇c a/Es.
    #[arg(long)]
    ca: f64,
    /// The near-center body's starting height, in a.
    #[arg(long)]
    z0: f64,
    /// Lateral offset of the near-wall body, in a.
    #[arg(long)]
    dy: f64,
    /// How much lower the near-wall body starts, in a.
    #[arg(long)]
    dz: f64,
    /// Starting separation along the flow, in a.
    #[arg(long, default_value_t = hemoflux_core::scene::collision::DEFAULT_DX)]
    dx: f64,
    /// The separation after passing at which the run stops, in a (default 14).
    #[arg(long)]
    dx_end: Option<f64>,
    /// Pairs with dy or dz beyond this are not simulated (Δ = 0), in a.
    #[arg(long, default_value_t = hemoflux_core::theory::input::defaults::CUTOFF)]
    cutoff: f64,
    /// Contact repulsion strength ε, in µγ̇c (0: none; docs/collision.md).
    #[arg(long, default_value_t = hemoflux_core::scene::collision::DEFAULT_REPULSION_STRENGTH)]
    repulsion_strength: f64,
    /// Contact repulsion range, in shortest rest edges of the mesh.
    #[arg(long, default_value_t = hemoflux_core::scene::collision::DEFAULT_REPULSION_RANGE)]
    repulsion_range: f64,
    /// The sphere's diameter in µm (pairs cs and sc; 0.846 to 5.64).
    #[arg(long, default_value_t = 1.0)]
    sphere_diameter_um: f64,
    /// Each red blood cell's orientation at release: vorticity (symmetry axis along y) or
    /// wall-normal (lying flat); the lone lifts subtracted are released the same way.
    #[arg(long, default_value = "vorticity")]
    orientation: String,
    /// The release phase's index, 0 to 63 (0: platelets flat at dx): platelets are tilted to
    /// the Halton orbit phases of the index, a pair without a platelet starts at dx + 6 p
    /// (docs/collision.md, "Release phases").
    #[arg(long, default_value_t = 0)]
    phase: u32,
    /// How long a pair of cells may be followed past dx_end, each cell alone, until both Δ
    /// change by at most the settling tolerance over --settle-window, in 1/γ̇c (0: stop at dx_end;
    /// docs/collision.md, "Continuing a pass").
    #[arg(long, default_value_t = 0.0)]
    settle_time: f64,
    /// The window over which a continued pass judges its late change, in 1/γ̇c.
    #[arg(long, default_value_t = hemoflux_core::scene::collision::DEFAULT_SETTLE_WINDOW)]
    settle_window: f64,
    /// The time by which the bodies must have separated to dx_end, in 1/γ̇c; a pass not done by
    /// then ends with the outcome not_passed (default: 4 times the undisturbed passing time
    /// (dx + dx_end)/δu₀; docs/collision.md, "Outcomes of a pass").
    #[arg(long)]
    time_limit: Option<f64>,
    /// Rough contact between the two platelets of a pp pair: the roughness height in a, in
    /// (0, 0.1], at which their surfaces are held apart instead of the repulsion's push (default:
    /// smooth; docs/collision.md, "Rough contact").
    #[arg(long)]
    roughness: Option<f64>,
    /// Directory keeping the single-cell lift trajectories subtracted, for the next run to reuse.
    #[arg(long)]
    cache_dir: Option<std::path::PathBuf>,
    #[command(flatten)]
    tier: TierArgs,
}

pub(crate) fn collision(a: CollisionArgs, out: Option<&Path>, json: bool) -> Result<(), Failure> {
    use hemoflux_core::scene::collision::{
        CollisionError, CollisionRun, CollisionSample, LiftCache, Pair,
    };
    let (fidelity, tier) = a.tier.tier()?;
    let pair = Pair::parse(&a.pair)
        .ok_or_else(|| bad(format!("pair: {:?} is not one of {}", a.pair, Pair::NAMES)))?;
    let run = CollisionRun {
        dx: a.dx,
        dx_end: a.dx_end,
        cutoff: a.cutoff,
        repulsion_strength: a.repulsion_strength,
        repulsion_range: a.repulsion_range,
        sphere_radius: sphere_radius(a.sphere_diameter_um),
        orientation: orientation(&a.orientation)?,
        phase: a.phase,
        settle_time: a.settle_time,
        settle_window: a.settle_window,
        time_limit: a.time_limit,
        roughness: a.roughness,
        tier,
        ..CollisionRun::new(pair, a.lz, a.ca, a.z0, a.dy, a.dz, fidelity)
    };
    let dx = run.release().dx;
    // A progress line on stderr at every fifth of the separation to cover.
    let end = run
        .dx_end
        .unwrap_or(hemoflux_core::scene::collision::DEFAULT_DX_END);
    let step = 0.2 * (dx + end);
    let next = std::cell::Cell::new(-dx + step);
    let progress = |s: &CollisionSample| {
        if s.separation >= next.get() {
            eprintln!(
                "t {:.1}: separation {:.2} → {}: z {:.4} / {:.4}, gap {:.3}",
                s.t, s.separation, end, s.z_near_center, s.z_near_wall, s.gap
            );
            next.set(next.get() + step);
        }
    };
    let lifts = match &a.cache_dir {
        Some(dir) => LiftCache::with_dir(dir).map_err(|e| io_failure(dir, e))?,
        None => LiftCache::new(),
    };
    let report = run
        .run_with_progress(&WallCache::new(), &lifts, &progress)
        .map_err(|e| scene_failure(matches!(e, CollisionError::Input { .. }), e))?;
    let show = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    let rows = report.trajectory.iter().map(|s| {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t,
            s.separation,
            s.z_near_center,
            s.z_near_wall,
            s.dy,
            s.gap,
            show(s.delta_near_center),
            show(s.delta_near_wall),
            s.extent_y[0],
            s.extent_y[1],
            s.extent_z[0],
            s.extent_z[1]
        )
    });
    let header = "t,separation,z_near_center,z_near_wall,dy,gap,delta_near_center,delta_near_wall,extent_y_near_center,extent_y_near_wall,extent_z_near_center,extent_z_near_wall";
    let inputs = serde_json::json!({
        "pair": a.pair, "lz": run.lz, "ca": run.ca, "z0": run.z0, "dy": run.dy, "dz": run.dz,
        "dx": run.dx, "dx_end": end, "orientation": run.orientation, "fidelity": a.tier.fidelity,
        "sphere_diameter_um": a.sphere_diameter_um, "phase": run.phase, "release": report.release,
        "settle_time": run.settle_time, "settle_window": run.settle_window,
        "time_limit": run.time_limit, "roughness": run.roughness,
    });
    if write_outputs(out, header, rows, &report, inputs, json, None)? {
        return Ok(());
    }
    println!(
        "delta_near_center {:.5}\ndelta_near_wall {:.5}\nz_final_near_center {:.4}\nz_final_near_wall {:.4}\nsteps {}\nseconds {:.1}\narea_drift {:.3e}\nvolume_drift {:.3e}",
        report.delta_near_center, report.delta_near_wall, report.z_final_near_center, report.z_final_near_wall, report.steps, report.seconds + report.lift_seconds, report.area_drift, report.volume_drift
    );
    use hemoflux_core::scene::collision::PassOutcome;
    let late = if report.continued > 0.0 {
        format!(
            "its time mean from dx_end on, over {:.1} time units, moved since the mean over the first half of them",
            report.continued
        )
    } else {
        "Δ changed over the last half of the separation".to_string()
    };
    match report.outcome {
        PassOutcome::Settled => println!("outcome settled"),
        PassOutcome::Unsettled => println!(
            "outcome unsettled: by more than max(0.01 a, 10 % of |Δ|), {late}"
        ),
        PassOutcome::Receding { time, separation, largest } => println!(
            "outcome receding: the bodies never meet (at t = {time:.1} the separation is {separation:.3} after {largest:.3}); Δ = 0 by rule"
        ),
        PassOutcome::NotPassed { time, separation, target } => println!(
            "outcome not_passed: at t = {time:.1} the separation is {separation:.3} of {target:.3}; {}",
            if separation >= 0.0 {
                "they had crossed: Δ at the stop, its change since the crossing as the late change"
            } else {
                "they had not crossed: Δ = 0 by rule"
            }
        ),
        PassOutcome::BeyondCutoff => {}
    }
    if report.simulated {
        println!(
            "(t = {:.2}; own lift to {:.4} / {:.4} in {:.1} s of the total; late change {:+.1e} / {:+.1e} ({late}); smallest gap {:.3} a between the bodies, {:.3} a to the wall; interaction at release {:.1e} against lift {:.1e} a γ̇c; dt {:.3e}, smallest {:.3e}, {} rejected; {} vertices per cell, {} wall nodes)",
            report.t_final, report.z_lift_near_center, report.z_lift_near_wall, report.lift_seconds, report.delta_change_late[0], report.delta_change_late[1], report.min_gap, report.min_wall_gap, report.start_interaction, report.start_lift, report.dt, report.min_dt, report.rejected_steps, report.vertices, report.wall_nodes
        );
    } else if report.outcome == PassOutcome::BeyondCutoff {
        println!("(beyond the cutoff {}: not simulated, Δ = 0)", run.cutoff);
    }
    Ok(())
}

/// An outcome's name in CSV: its serialized `kind`.
fn outcome_name(outcome: &hemoflux_core::scene::collision::PassOutcome) -> String {
    serde_json::to_value(outcome)
        .ok()
        .and_then(|v| v["kind"].as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The inputs of `hemoflux run table`.
#[derive(Debug, clap::Args)]
pub(crate) struct TableArgs {
    /// The bodies, near-center first: cc (two red blood cells), pp (two rigid platelets; --ca plays no part), cp (a platelet near the center, a cell nearer the wall), pc (the reverse), cs (a rigid sphere near the center, a cell nearer the wall) or sc (the reverse).
    #[arg(long)]
    pair: String,
    /// Channel height L_z, in a.
    #[arg(long)]
    lz: f64,
    /// Capillary number µγ̇c a/Es.
    #[arg(long)]
    ca: f64,
    /// The near-center body's starting heights, comma-separated, increasing.
    #[arg(long, value_delimiter = ',', required = true)]
    z0: Vec<f64>,
    /// Lateral offsets (the table's dy axis).
    #[arg(long, value_delimiter = ',', required = true)]
    dy: Vec<f64>,
    /// Height offsets (the table's dz axis).
    #[arg(long, value_delimiter = ',', required = true)]
    dz: Vec<f64>,
    /// The table's z axis, final distance from the nearer wall (default: the z0 list).
    #[arg(long, value_delimiter = ',')]
    z: Option<Vec<f64>>,
    /// Starting separation along the flow, in a (default 8).
    #[arg(long)]
    dx: Option<f64>,
    /// Separation after passing at which each run stops, in a (default 14).
    #[arg(long)]
    dx_end: Option<f64>,
    /// The sphere's diameter in µm (pairs cs and sc; 0.846 to 5.64).
    #[arg(long, default_value_t = 1.0)]
    sphere_diameter_um: f64,
    /// Each red blood cell's orientation at release: vorticity (symmetry axis along y) or
    /// wall-normal (lying flat); the lone lifts subtracted are released the same way.
    #[arg(long, default_value = "vorticity")]
    orientation: String,
    /// Rough contact between the two platelets of every pp pass: the roughness height in a, in
    /// (0, 0.1] (default: smooth; docs/collision.md, "Rough contact").
    #[arg(long)]
    roughness: Option<f64>,
    /// Directory keeping the single-cell lift trajectories, for the next table to reuse.
    #[arg(long)]
    cache_dir: Option<std::path::PathBuf>,
    #[command(flatten)]
    tier: TierArgs,
}

pub(crate) fn table(
    a: TableArgs,
    out: &Path,
    runs_csv: Option<&Path>,
    json: bool,
) -> Result<(), Failure> {
    use hemoflux_core::scene::collision::{LiftCache, Pair};
    use hemoflux_core::scene::table::{TableError, TableRun};
    let (fidelity, tier) = a.tier.tier()?;
    let pair = Pair::parse(&a.pair)
        .ok_or_else(|| bad(format!("pair: {:?} is not one of {}", a.pair, Pair::NAMES)))?;
    let run = TableRun {
        pair,
        lz: a.lz,
        ca: a.ca,
        fidelity,
        tier,
        z0: a.z0,
        dy: a.dy,
        dz: a.dz,
        z: a.z,
        dx: a.dx,
        dx_end: a.dx_end,
        sphere_radius: Some(sphere_radius(a.sphere_diameter_um)),
        orientation: orientation(&a.orientation)?,
        roughness: a.roughness,
    };
    let input = |e: &TableError| {
        matches!(
            e,
            TableError::Input { .. }
                | TableError::Run {
                    source: hemoflux_core::scene::collision::CollisionError::Input { .. },
                    ..
                }
        )
    };
    run.validate().map_err(|e| scene_failure(input(&e), e))?;
    let lifts = match &a.cache_dir {
        Some(dir) => LiftCache::with_dir(dir).map_err(|e| io_failure(dir, e))?,
        None => LiftCache::new(),
    };
    let bar = indicatif::ProgressBar::new((run.z0.len() * run.dy.len() * run.dz.len()) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} collisions {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let report = run
        .run(&WallCache::new(), &lifts, &|done, _| {
            bar.set_position(done as u64)
        })
        .map_err(|e| scene_failure(input(&e), e))?;
    bar.finish_and_clear();
    let text = serde_json::to_string_pretty(&report.table).map_err(|e| Failure {
        code: 1,
        message: e.to_string(),
    })? + "\n";
    write_file_atomically(out, &text)?;
    if let Some(path) = runs_csv {
        let mut csv = String::from(
            "z0,dy,dz,simulated,outcome,delta_near_center,delta_near_wall,z_final_near_center,z_final_near_wall,delta_change_late_near_center,delta_change_late_near_wall,t_final,steps,seconds,lift_seconds,area_drift,volume_drift,min_gap\n",
        );
        for e in &report.runs {
            let r = &e.report;
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:e},{:e},{}\n",
                e.z0,
                e.dy,
                e.dz,
                r.simulated,
                outcome_name(&r.outcome),
                r.delta_near_center,
                r.delta_near_wall,
                r.z_final_near_center,
                r.z_final_near_wall,
                r.delta_change_late[0],
                r.delta_change_late[1],
                r.t_final,
                r.steps,
                r.seconds,
                r.lift_seconds,
                r.area_drift,
                r.volume_drift,
                r.min_gap
            ));
        }
        write_file_atomically(path, &csv)?;
    }
    if json {
        return print_pretty_json(&report);
    }
    println!(
        "wrote {} ({} z × {} dy × {} dz) from {} collisions in {:.1} s",
        out.display(),
        report.table.z.len(),
        report.table.dy.len(),
        report.table.dz.len(),
        report.runs.len(),
        report.seconds
    );
    Ok(())
}

/// Writes `text` to `path` with the one atomic writer ([`hemoflux_core::atomic`]).
fn write_file_atomically(path: &Path, text: &str) -> Result<(), Failure> {
    hemoflux_core::atomic::write_file(path, text.as_bytes()).map_err(|e| io_failure(path, e))
}
