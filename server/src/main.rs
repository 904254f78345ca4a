//! `hemoflux`: the user's command line.
//!
//! - `hemoflux profile INPUT.json --out DIR`: solve the flux-balance theory for RBC (and trace) profiles.
//! - `hemoflux serve`: the sweep coordinator; `submit`, `status`, `results`: its client.
//! - `hemoflux run`: run one job in this process.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde_json::Value;
use std::time::Instant;

use clap::{Parser, Subcommand};
use hemoflux_core::theory::design::{self, DesignRequest};
use hemoflux_core::theory::sensitivity::{sensitivities, HtSensitivity, ParameterSensitivity};
use hemoflux_core::theory::uncertainty::{self, HtUncertainty, Interval, UncertaintyRequest};
use hemoflux_core::theory::{
    input::validate_ht, Prediction, PreparedTheory, TheoryError, TheoryInput,
};

mod client;
mod compare;
use hemoflux_server::profile_output;
mod run_scene;

use run_scene::{CollisionArgs, LiftArgs, TableArgs};

#[derive(Debug, Parser)]
#[command(
    name = "hemoflux",
    version,
    about = "Predict RBC, platelet and sphere distributions across a microchannel"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve the flux-balance theory (Qi & Shaqfeh 2017) for the profiles of one input file.
    Profile {
        /// Theory input (JSON; see docs/theory-input.md).
        input: PathBuf,
        /// Directory for profile.csv and summary.json (created if missing; written only on success).
        #[arg(long)]
        out: PathBuf,
        /// Hematocrits to solve for, comma-separated; overrides the input's `ht`.
        #[arg(long, value_delimiter = ',')]
        ht: Option<Vec<f64>>,
        /// Fit D̄ so that the cell-free layer is this thick (in units of a), at every hematocrit.
        #[arg(long)]
        fit_d_bar: Option<f64>,
        /// Print the summary to stdout as JSON (an array when several hematocrits are solved).
        #[arg(long)]
        json: bool,
        /// Draw this many input sets from the input's `uncertainty` section, solve each, and report
        /// every summary quantity's median and 90 % interval and the profile's band (1 to 10 000;
        /// docs/theory.md "Error bars").
        #[arg(long, value_name = "N")]
        uncertainty: Option<usize>,
        /// Seed of the draws (the same seed gives the same draws).
        #[arg(long, default_value_t = 1, requires = "uncertainty")]
        seed: u64,
        /// Also write sensitivity.json: ∂l/∂p and ∂φ_center/∂p for ξ, α and every cc entry, by the
        /// adjoint, with each one's share of the variance where the input states uncertainties;
        /// print the ten largest (docs/theory.md "Sensitivity").
        #[arg(long)]
        sensitivity: bool,
    },
    /// Which hematocrit gives a target cell-free layer, centerline fraction or trace wall ratio, by
    /// root-finding on the theory (docs/theory.md "Design queries").
    Design {
        /// Theory input (JSON; see docs/theory-input.md).
        input: PathBuf,
        /// cfl_thickness_a, cfl_thickness_um, centerline_phi, trace_peak_z_a,
        /// trace_peak_relative or trace_wall_ratio.
        #[arg(long)]
        quantity: String,
        /// The value wanted.
        #[arg(long, allow_negative_numbers = true)]
        target: f64,
        /// The hematocrits searched, low and high.
        #[arg(long, value_delimiter = ',', default_values_t = [0.05, 0.45])]
        ht_range: Vec<f64>,
        /// Draws of the input's stated uncertainties for the answer's 90 % interval (1 to 10 000).
        #[arg(long, value_name = "N")]
        uncertainty: Option<usize>,
        /// Seed of the draws.
        #[arg(long, default_value_t = 1, requires = "uncertainty")]
        seed: u64,
        /// Print the answer as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the sweep coordinator on a SQLite file.
    Serve {
        /// Database file (created with its migrations if missing).
        #[arg(long, default_value = "hemoflux.sqlite")]
        db: PathBuf,
        /// Address to listen on; loopback unless told otherwise. Port 0 picks a free port.
        #[arg(long, default_value = "127.0.0.1:8080")]
        bind: String,
        /// Bearer token required on submissions and the worker protocol (default: the admin token
        /// in DB.token, created at first start).
        #[arg(long, env = "HEMOFLUX_TOKEN")]
        token: Option<String>,
        /// Require no token (loopback binds only): anyone on this machine may submit and work.
        #[arg(long, conflicts_with = "token")]
        insecure_no_token: bool,
        /// Lease duration in seconds, 0.1 to 86400 (workers heartbeat at a third of it).
        #[arg(long, default_value_t = 30.0)]
        lease_seconds: f64,
        /// Attempts before a job that keeps failing or crashing fails for good.
        #[arg(long, default_value_t = 3)]
        max_attempts: i64,
        /// Seconds a connection may take to send a request's headers, and may stay idle between
        /// requests, before it is closed (0.1 to 3600).
        #[arg(long, default_value_t = 10.0)]
        header_timeout: f64,
        /// Seconds a request's body may take to arrive after its headers (408 after; 0.1 to 3600).
        #[arg(long, default_value_t = 30.0)]
        body_timeout: f64,
        /// Connections open at once; one more is closed when accepted.
        #[arg(long, default_value_t = 256)]
        max_connections: usize,
        /// Megabytes a second of answers to reads without the admin token, shared by all such
        /// readers (0.1 to 10000; docs/api.md "Limits").
        #[arg(long, default_value_t = 4.0)]
        read_rate_mb: f64,
    },
    /// Run the demo: a coordinator on an embedded SQLite file, worker processes, a draft study on a
    /// small grid with live progress, and its profiles written as CSV and SVG (docs/api.md).
    Demo {
        /// Worker processes to start.
        #[arg(long, default_value_t = 2)]
        workers: usize,
        /// Directory for the database, the caches, the worker logs and the profiles.
        #[arg(long, default_value = "hemoflux-demo")]
        out: PathBuf,
        /// Shipped results to load and answer the shipped study from (docs/data.md); skipped,
        /// saying so, when the directory does not exist.
        #[arg(long, default_value = "data/results")]
        shipped: PathBuf,
    },
    /// Submit a study (JSON, see docs/api.md): the sweeps of one prediction, solved when they are done.
    Study {
        /// Study request file.
        file: PathBuf,
        /// Follow it with a progress bar until it ends.
        #[arg(long)]
        watch: bool,
        /// When it is done, write profile.csv, profile.svg, summary.json and theory-input.json here
        /// (implies --watch).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Submit a sweep (JSON, see docs/api.md).
    Submit {
        /// Sweep request file.
        file: PathBuf,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// The coordinator's studies, sweeps or jobs (a page at a time) or workers, as a table (or the
    /// JSON answer).
    List {
        /// What to list: studies, sweeps, jobs or workers.
        #[arg(value_parser = ["studies", "sweeps", "jobs", "workers"])]
        what: String,
        /// Jobs only in this state: queued, leased, done, failed or cancelled.
        #[arg(long)]
        state: Option<String>,
        /// Position of the first entry.
        #[arg(long, default_value_t = 0)]
        offset: i64,
        /// Most entries.
        #[arg(long, default_value_t = 100)]
        limit: i64,
        /// Print the coordinator's JSON answer instead of the table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Cancel a sweep's or a running study's queued jobs (those no other live sweep needs).
    Cancel {
        /// What to cancel: sweep or study.
        #[arg(value_parser = ["sweep", "study"])]
        what: String,
        /// Its id.
        id: i64,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Queue a sweep's, or a failed or cancelled study's, failed and cancelled jobs again.
    Retry {
        /// What to retry: sweep or study.
        #[arg(value_parser = ["sweep", "study"])]
        what: String,
        /// Its id.
        id: i64,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Follow a submitted study until it ends, then print its status (or write its files).
    Watch {
        /// Study id.
        id: i64,
        /// Directory for profile.csv, profile.svg, summary.json and theory-input.json once done.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Progress of a sweep.
    Status {
        /// Sweep id.
        id: i64,
        /// Follow it with a progress bar until it completes.
        #[arg(long)]
        watch: bool,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Results of a sweep.
    Results {
        /// Sweep id.
        id: i64,
        /// Output format.
        #[arg(long, default_value = "json")]
        format: String,
        #[command(flatten)]
        server: client::ServerArgs,
    },
    /// Write a store's results (of this solver version) as JSON Lines, the shipped format of
    /// `data/` (docs/data.md).
    Export {
        /// Database file.
        #[arg(long, default_value = "hemoflux.sqlite")]
        db: PathBuf,
        /// Only the results of this study's jobs.
        #[arg(long)]
        study: Option<i64>,
        /// The file to write (replaced atomically).
        #[arg(long)]
        out: PathBuf,
    },
    /// Load shipped results (every *.jsonl under DIR, docs/data.md) into a store, each verified
    /// (identity, solver version, provenance); all or nothing, and a second run stores nothing new.
    Import {
        /// Directory of *.jsonl files.
        dir: PathBuf,
        /// Database file (created with its migrations if missing).
        #[arg(long, default_value = "hemoflux.sqlite")]
        db: PathBuf,
    },
    /// Boundary-integral problems: rigid bodies (docs/bim-spec.md), capsules (docs/membrane.md).
    Bim {
        #[command(subcommand)]
        what: BimCommand,
    },
    /// Run reference cases of the boundary-integral solver and print computed against reference.
    Validate {
        #[command(subcommand)]
        what: ValidateCommand,
    },
    /// Benchmarks (speed belongs here, not in tests).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Plots of the project's data (docs/api.md "Tables").
    Plot {
        #[command(subcommand)]
        what: PlotCommand,
    },
    /// Run one job in this process and print its output as JSON (the worker's code path).
    Run {
        #[command(subcommand)]
        job: RunCommand,
    },
    /// Lift runs (`run lift --out DIR`) against t*, as the seed's Fig. 6 plots them: each run's rise
    /// z − z0 at equal t*, the spread of the rises over their mean, and lifts.svg of the rise
    /// against t* (docs/lift.md).
    CompareLifts {
        /// Run directories, each with summary.json and trajectory.csv.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Compare the rises every this much t*.
        #[arg(long, default_value_t = 10.0)]
        every: f64,
        /// Also draw the law dz/dt* = ξ/z^α integrated from the first run's start (XI,ALPHA).
        #[arg(long, value_delimiter = ',')]
        law: Option<Vec<f64>>,
        /// Directory for lifts.svg.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the comparison as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
enum BimCommand {
    /// Solve the problem in SPEC (JSON) and print each body's force, torque and motion.
    Solve {
        /// The problem, as JSON (docs/bim-spec.md).
        spec: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// A spherical capsule in unbounded simple shear from rest: Taylor deformation, inclination,
    /// area and volume change (docs/membrane.md).
    CapsuleShear {
        /// Membrane law.
        #[arg(long, value_enum)]
        law: MembraneLaw,
        /// Skalak's area-dilatation parameter C (Skalak only).
        #[arg(long)]
        c: Option<f64>,
        #[command(flatten)]
        run: ShearArgs,
    },
    /// A red blood cell in unbounded simple shear (Skalak, area modulus 100 µγ̇a, bending
    /// 3.3e-3 a² Gs; docs/design.md "Defaults"): revolution period, Taylor deformation, area and
    /// volume change.
    RbcShear {
        #[command(flatten)]
        run: ShearArgs,
    },
    /// Quasi-static optical-tweezers stretching of a red blood cell (Mills et al. 2004): axial and
    /// transverse diameters at equilibrium (docs/membrane.md).
    Stretch {
        /// Total force on each bead, in pN.
        #[arg(long)]
        force_pn: f64,
        /// Skalak's area parameter C (100: the area changes by less than 0.2 %).
        #[arg(long, default_value_t = 100.0)]
        c: f64,
        /// Mesh level of the cell.
        #[arg(long, default_value_t = 3)]
        level: u32,
        /// Helfrich bending modulus in Gs a² (0: none; the seed's cell has 3.3e-3).
        #[arg(long, default_value_t = 0.0)]
        bending: f64,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// A membrane in shear: capillary number, mesh, duration, step, output.
#[derive(Debug, clap::Args)]
struct ShearArgs {
    /// Capillary number µγ̇a/Gs (for neo-Hookean Es = 3Gs, so Ca_E = Ca/3).
    #[arg(long)]
    ca: f64,
    /// Icosphere level of the mesh (2: 162 vertices, 3: 642, 4: 2562).
    #[arg(long, default_value_t = 3)]
    level: u32,
    /// Strain γ̇t to run to.
    #[arg(long)]
    strain: f64,
    /// Step factor of the stability estimate (docs/membrane.md).
    #[arg(long, default_value_t = hemoflux_core::bim::cell::DEFAULT_CFL)]
    cfl: f64,
    /// Step with the ROS2 W-method at this largest step, the in-plane stiffness implicit
    /// (docs/membrane.md); without it, Heun's explicit method at the stability estimate.
    #[arg(long)]
    dt: Option<f64>,
    /// The local mobility of the ROS2 implicit stages, in a.
    #[arg(long, default_value_t = hemoflux_core::bim::cell::ROS2_MOBILITY)]
    mobility: f64,
    /// Print the report (with the shape history) as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MembraneLaw {
    /// Skalak et al. (1973), shear modulus Gs and area parameter C.
    Skalak,
    /// Neo-Hookean, Es = 3Gs.
    NeoHookean,
}

#[derive(Debug, Subcommand)]
enum ValidateCommand {
    /// Rigid bodies: sphere and platelet spheroid in free space (drag and torque), simple cubic
    /// arrays of spheres (K(φ)), and every case of `validate wall`; minutes.
    Rigid {
        /// Icosphere level of the meshes.
        #[arg(long, default_value_t = 3)]
        level: u32,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Rigid spheres near the wall of the periodic box: Brenner's normal-approach drag, Goldman, Cox &
    /// Brenner's functions, Faxén's midplane drag between two walls; three minutes at level 3.
    Wall {
        /// Icosphere level of the sphere.
        #[arg(long, default_value_t = 3)]
        level: u32,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Membranes: uniaxial tension of the laws, a spherical capsule in shear against
    /// small-deformation theory and Ramanujan & Pozrikidis (1998); a minute or two at level 3.
    Membrane {
        /// Icosphere level of the capsule.
        #[arg(long, default_value_t = 3)]
        level: u32,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
enum PlotCommand {
    /// Heat maps of Δ tables: from a theory input (each of tables.cc, cp, pp), an answer of
    /// `GET /v1/tables/{pair}` or a bare table, table-NAME.svg into DIR, one row of panels per δy,
    /// each body's |Δ| over z and δz.
    Table {
        /// The JSON file.
        input: PathBuf,
        /// Directory for the SVGs (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Lease + complete cycles against an in-process coordinator on a fresh SQLite file.
    Protocol {
        /// Jobs to lease and complete.
        #[arg(long, default_value_t = 5000)]
        cycles: usize,
        /// Concurrent client connections.
        #[arg(long, default_value_t = 8)]
        connections: usize,
        /// Beside them, one client looping the largest read (the sweep's results, every job of
        /// it) for as long as they run.
        #[arg(long)]
        reader: bool,
        /// The coordinator's read budget for the reader, MB/s (as `serve --read-rate-mb`).
        #[arg(long, default_value_t = 4.0)]
        read_rate_mb: f64,
    },
}

#[derive(Debug, Subcommand)]
enum RunCommand {
    /// One red blood cell released at z0 lifting off the wall in pressure-driven flow (seed §II.D):
    /// prints the fit of u_lift = ξ γ̇0(z)/z^α, the final height and t*, and the drifts.
    Lift {
        #[command(flatten)]
        args: Box<LiftArgs>,
        /// Directory for trajectory.csv and summary.json (written only on success).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the report (with the trajectory) as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Two bodies passing each other in pressure-driven flow (seed §II.D): prints the cross-stream
    /// displacements Δ of both, their own lift subtracted, and their final heights.
    Collision {
        #[command(flatten)]
        args: Box<CollisionArgs>,
        /// Directory for trajectory.csv and summary.json (written only on success).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the report (with the trajectory) as JSON.
        #[arg(long)]
        json: bool,
    },
    /// A whole displacement table from a grid of collisions on this machine, in the format
    /// `hemoflux profile` reads (`tables.cc`), with a progress bar.
    Table {
        #[command(flatten)]
        args: Box<TableArgs>,
        /// The table's file (JSON, written only on success).
        #[arg(long)]
        out: PathBuf,
        /// Also write every run's displacements, heights, cost and drifts to this CSV file.
        #[arg(long)]
        runs: Option<PathBuf>,
        /// Print the table and every run's report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The diagnostic probe job.
    Probe {
        /// Millions of recurrence steps.
        #[arg(long)]
        work: f64,
        /// Start value.
        #[arg(long)]
        seed: f64,
    },
}

/// A failure, with the exit code it maps to: 2 for bad input, 1 for a solve that did not succeed.
pub(crate) struct Failure {
    pub(crate) code: u8,
    pub(crate) message: String,
}

impl From<TheoryError> for Failure {
    fn from(e: TheoryError) -> Self {
        let code = if matches!(
            e,
            TheoryError::InvalidInput { .. } | TheoryError::FitUnreachable { .. }
        ) {
            2
        } else {
            1
        };
        Failure {
            code,
            message: e.to_string(),
        }
    }
}

/// Bad input: exit code 2 with `message`.
pub(crate) fn bad(message: String) -> Failure {
    Failure { code: 2, message }
}

pub(crate) fn io_failure(path: &Path, e: std::io::Error) -> Failure {
    Failure {
        code: 1,
        message: format!("{}: {e}", path.display()),
    }
}

/// `hemoflux bim …`.
fn bim(what: BimCommand) -> Result<(), Failure> {
    match what {
        BimCommand::Solve { spec, json } => bim_solve(&spec, json),
        BimCommand::CapsuleShear { law, c, run } => capsule_shear(law, c, &run),
        BimCommand::RbcShear { run: a } => {
            use hemoflux_core::bim::cell::CellRun;
            if !(a.ca.is_finite() && a.ca > 0.0) {
                Err(Failure {
                    code: 2,
                    message: "ca: must be a positive number".into(),
                })
            } else {
                cell_run(
                    CellRun {
                        integrator: a.integrator(),
                        ..CellRun::rbc_in_shear(a.ca, a.level, a.strain, a.cfl)
                    },
                    a.json,
                )
            }
        }
        BimCommand::Stretch {
            force_pn,
            c,
            level,
            bending,
            json,
        } => stretch(force_pn, c, level, bending, json),
    }
}

/// `hemoflux validate …`.
fn validate_command(what: ValidateCommand) -> Result<(), Failure> {
    use hemoflux_core::bim::reference;
    match what {
        ValidateCommand::Rigid { level, json } => validate(level, json, reference::all_rigid_cases),
        ValidateCommand::Wall { level, json } => validate(level, json, reference::wall_cases),
        ValidateCommand::Membrane { level, json } => {
            validate(level, json, reference::membrane_cases)
        }
    }
}

/// `hemoflux run …`.
fn run_command(job: RunCommand) -> Result<(), Failure> {
    match job {
        RunCommand::Lift { args, out, json } => run_scene::lift(*args, out.as_deref(), json),
        RunCommand::Collision { args, out, json } => {
            run_scene::collision(*args, out.as_deref(), json)
        }
        RunCommand::Table {
            args,
            out,
            runs,
            json,
        } => run_scene::table(*args, &out, runs.as_deref(), json),
        RunCommand::Probe { work, seed } => client::run_job(&hemoflux_jobs::spec::JobSpec::Probe {
            work,
            seed,
            crash: false,
        }),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Profile {
            input,
            out,
            ht,
            fit_d_bar,
            json,
            uncertainty,
            seed,
            sensitivity,
        } => run_profile(
            &input,
            &out,
            ht,
            fit_d_bar,
            json,
            uncertainty.map(|draws| UncertaintyRequest { draws, seed }),
            sensitivity,
        ),
        Command::Design {
            input,
            quantity,
            target,
            ht_range,
            uncertainty,
            seed,
            json,
        } => run_design(
            &input,
            quantity,
            target,
            &ht_range,
            uncertainty.map(|draws| UncertaintyRequest { draws, seed }),
            json,
        ),
        Command::Serve {
            db,
            bind,
            token,
            insecure_no_token,
            lease_seconds,
            max_attempts,
            header_timeout,
            body_timeout,
            max_connections,
            read_rate_mb,
        } => client::serve(
            &db,
            &bind,
            client::TokenChoice::from_flags(token, insecure_no_token),
            lease_seconds,
            max_attempts,
            header_timeout,
            body_timeout,
            max_connections,
            read_rate_mb,
        ),
        Command::Submit { file, server } => client::submit(&file, &server),
        Command::Demo {
            workers,
            out,
            shipped,
        } => client::demo(workers, &out, &shipped),
        Command::Study {
            file,
            watch,
            out,
            server,
        } => client::study(&file, watch, out.as_deref(), &server),
        Command::Status { id, watch, server } => client::status(id, watch, &server),
        Command::Watch { id, out, server } => client::watch(id, out.as_deref(), &server),
        Command::Cancel { what, id, server } => client::act(&what, id, "cancel", &server),
        Command::Retry { what, id, server } => client::act(&what, id, "retry", &server),
        Command::List {
            what,
            state,
            offset,
            limit,
            json,
            server,
        } => client::list(&what, state.as_deref(), offset, limit, json, &server),
        Command::Results { id, format, server } => client::results(id, &format, &server),
        Command::Export { db, study, out } => client::export(&db, study, &out),
        Command::Import { dir, db } => client::import(&dir, &db),
        Command::Bim { what } => bim(what),
        Command::Validate { what } => validate_command(what),
        Command::Bench {
            what:
                BenchCommand::Protocol {
                    cycles,
                    connections,
                    reader,
                    read_rate_mb,
                },
        } => client::bench_protocol(cycles, connections, reader, read_rate_mb),
        Command::Run { job } => run_command(job),
        Command::Plot {
            what: PlotCommand::Table { input, out },
        } => plot_tables(&input, &out),
        Command::CompareLifts {
            dirs,
            every,
            law,
            out,
            json,
        } => compare::compare_lifts(&dirs, every, law.as_deref(), out.as_deref(), json),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

/// `hemoflux profile`'s request checked against its input before anything is solved: the input,
/// the hematocrits (the input's own when none are given), `--fit-d-bar`, the draws and
/// `--sensitivity`; the hematocrits to solve.
fn profile_request(
    input: &TheoryInput,
    ht: Option<Vec<f64>>,
    fit_d_bar: Option<f64>,
    uncertainty: Option<&UncertaintyRequest>,
    sensitivity: bool,
) -> Result<Vec<f64>, Failure> {
    input.validate()?;
    let hts = match ht {
        Some(list) => {
            if list.is_empty() {
                return Err(TheoryError::invalid("ht", "the --ht list is empty").into());
            }
            for &h in &list {
                validate_ht(h)?;
            }
            list
        }
        None => vec![input.hematocrit(None)?],
    };
    if let Some(l) = fit_d_bar {
        if !(l.is_finite() && l > 0.0) {
            return Err(TheoryError::invalid(
                "fit_d_bar",
                format!("must be > 0 (units of a), got {l}"),
            )
            .into());
        }
    }
    if let Some(request) = uncertainty {
        check_uncertainty(input, request, fit_d_bar)?;
    }
    if sensitivity && fit_d_bar.is_some() {
        return Err(TheoryError::invalid(
            "--sensitivity",
            "not with --fit-d-bar: the derivatives are taken at the input's D̄",
        )
        .into());
    }
    Ok(hts)
}

/// The summaries of every hematocrit asked for, in order: each solved one's summary (from
/// `solved`, in order), each failed one's error.
fn with_failures(solved: Value, hts: &[f64], failures: &[(f64, Failure)]) -> Value {
    let mut solved = match solved {
        Value::Array(items) => items,
        one => vec![one],
    }
    .into_iter();
    Value::Array(
        hts.iter()
            .map(|&h| match failures.iter().find(|(fh, _)| *fh == h) {
                Some((_, f)) => serde_json::json!({ "ht": h, "error": f.message }),
                None => solved.next().expect("one summary per solved hematocrit"),
            })
            .collect(),
    )
}

fn run_profile(
    path: &Path,
    out: &Path,
    ht: Option<Vec<f64>>,
    fit_d_bar: Option<f64>,
    json: bool,
    uncertainty: Option<UncertaintyRequest>,
    sensitivity: bool,
) -> Result<(), Failure> {
    let text = std::fs::read_to_string(path).map_err(|e| Failure {
        code: 2,
        message: format!("{}: {e}", path.display()),
    })?;
    let input = TheoryInput::from_json(&text)?;
    let hts = profile_request(&input, ht, fit_d_bar, uncertainty.as_ref(), sensitivity)?;
    let start = Instant::now();
    let prepared = PreparedTheory::new(&input)?;
    let assembly_seconds = start.elapsed().as_secs_f64();
    // Each hematocrit is solved on its own: the ones that solve are written, each failure is named.
    let mut predictions: Vec<Prediction> = Vec::with_capacity(hts.len());
    let mut failures: Vec<(f64, Failure)> = Vec::new();
    for &h in &hts {
        let p = match fit_d_bar {
            Some(l) => prepared.fit_d_bar(h, l),
            None => prepared.predict(h, input.d_bar),
        };
        match p {
            Ok(p) => predictions.push(p),
            Err(e) => failures.push((h, e.into())),
        }
    }
    if predictions.is_empty() {
        let (code, message) = match failures.as_slice() {
            [(_, f)] => (f.code, f.message.clone()),
            _ => (
                failures.iter().map(|(_, f)| f.code).max().unwrap_or(1),
                failures
                    .iter()
                    .map(|(h, f)| format!("Ht {h}: {}", f.message))
                    .collect::<Vec<_>>()
                    .join("\nerror: "),
            ),
        };
        return Err(Failure { code, message });
    }
    let mut summaries = profile_output::summaries_json(&predictions, assembly_seconds);
    let bands = match &uncertainty {
        Some(request) => sample_uncertainty(&input, &predictions, request, &mut summaries)?,
        None => Vec::new(),
    };
    if !failures.is_empty() {
        summaries = with_failures(summaries, &hts, &failures);
    }
    let title = format!(
        "hemoflux profile {}: L_z = {} a, D̄ = {}",
        path.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        prepared.input().lz,
        prepared.input().d_bar
    );
    let solved: Vec<f64> = predictions.iter().map(|p| p.summary.ht).collect();
    let derivatives = if sensitivity {
        sensitivities(&prepared, &solved, input.d_bar)?
    } else {
        Vec::new()
    };
    let extra: Vec<(&str, String)> = if sensitivity {
        let text = serde_json::to_string_pretty(&derivatives).expect("sensitivities serialize");
        vec![("sensitivity.json", text + "\n")]
    } else {
        Vec::new()
    };
    profile_output::write_atomically(
        out,
        &prepared,
        &predictions,
        &bands,
        &summaries,
        &title,
        &extra,
    )
    .map_err(|e| io_failure(out, e))?;
    print_profiles(&predictions, &summaries, out, json);
    if !json {
        print_intervals(&bands);
        print_sensitivities(&derivatives);
    }
    if failures.is_empty() {
        return Ok(());
    }
    for (h, f) in &failures {
        eprintln!("error: Ht {h}: {}", f.message);
    }
    Err(Failure {
        code: PARTIAL_EXIT,
        message: format!(
            "{} of {} hematocrits did not solve; the others were written",
            failures.len(),
            hts.len()
        ),
    })
}

/// What `hemoflux profile` prints: the summaries as JSON (and the warnings on stderr beside them),
/// or a line per hematocrit.
/// `hemoflux plot table`: the tables of the file, each checked as the theory checks it, drawn.
fn plot_tables(path: &Path, out: &Path) -> Result<(), Failure> {
    use hemoflux_core::theory::DeltaTable;
    let text = std::fs::read_to_string(path).map_err(|e| io_failure(path, e))?;
    let bad = |reason: String| Failure {
        code: 2,
        message: format!("{}: {reason}", path.display()),
    };
    let v: Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let mut tables: Vec<(String, Value)> = Vec::new();
    if let Some(t) = v.get("tables").and_then(Value::as_object) {
        for (name, table) in t {
            tables.push((format!("tables.{name}"), table.clone()));
        }
    } else if let Some(t) = v.get("table") {
        let pair = v.get("pair").and_then(Value::as_str).unwrap_or("table");
        tables.push((pair.to_string(), t.clone()));
    } else {
        tables.push(("table".to_string(), v.clone()));
    }
    let mut files = Vec::new();
    for (name, t) in tables {
        let table: DeltaTable =
            serde_json::from_value(t).map_err(|e| bad(format!("{name}: not a Δ table: {e}")))?;
        table.validate(&name)?;
        let short = name.trim_start_matches("tables.").to_string();
        let title = format!(
            "{short}: |Δ| of {} (largest {:.4} a)",
            path.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            table.max_delta()
        );
        println!(
            "{short}: z {} to {} a ({} planes), δy {:?}, δz {:?}, largest |Δ| {:.4} a",
            table.z[0],
            table.z[table.z.len() - 1],
            table.z.len(),
            table.dy,
            table.dz,
            table.max_delta()
        );
        files.push((
            format!("table-{short}.svg"),
            profile_output::table_svg(&title, &table),
        ));
    }
    let named: Vec<(&str, String)> = files.iter().map(|(n, b)| (n.as_str(), b.clone())).collect();
    profile_output::write_files_atomically(out, &named).map_err(|e| io_failure(out, e))?;
    println!("wrote {}", out.display());
    Ok(())
}

fn run_design(
    path: &Path,
    quantity: String,
    target: f64,
    ht_range: &[f64],
    draws: Option<UncertaintyRequest>,
    json: bool,
) -> Result<(), Failure> {
    let text = std::fs::read_to_string(path).map_err(|e| io_failure(path, e))?;
    let input = TheoryInput::from_json(&text)?;
    let &[lo, hi] = ht_range else {
        return Err(TheoryError::invalid("ht_range", "expected two hematocrits, LOW,HIGH").into());
    };
    let request = DesignRequest {
        quantity,
        target,
        ht_range: (lo, hi),
        d_bar: input.d_bar,
    };
    let answer = design::design(&input, &request, draws.as_ref())?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&answer).expect("the answer serializes")
        );
        return Ok(());
    }
    println!(
        "{} = {} at Ht {:.4} (there {:.4}; D̄ {})",
        answer.quantity, answer.target, answer.root.ht, answer.root.value, request.d_bar
    );
    if let (Some(iv), Some((n, reached))) = (answer.interval, answer.draws) {
        println!(
            "         Ht median {:.4}, 90 % interval [{:.4}, {:.4}] ({reached} of {n} draws reach the target)",
            iv.median, iv.low, iv.high
        );
    }
    if !answer.other_crossings.is_empty() {
        let others: Vec<String> = answer
            .other_crossings
            .iter()
            .map(|h| format!("{h:.3}"))
            .collect();
        println!(
            "         the target is crossed again near Ht {}",
            others.join(", ")
        );
    }
    for (h, e) in &answer.unsolved {
        println!("         Ht {h:.4} of the scan did not solve: {e}");
    }
    Ok(())
}

/// Refuses an uncertainty request before anything is solved: too few or too many draws, an input
/// without an `uncertainty` section, or a D̄ fit (whose D̄ would differ draw by draw).
fn check_uncertainty(
    input: &TheoryInput,
    request: &UncertaintyRequest,
    fit_d_bar: Option<f64>,
) -> Result<(), Failure> {
    request.check("--uncertainty", input)?;
    if fit_d_bar.is_some() {
        return Err(TheoryError::invalid(
            "--uncertainty",
            "not with --fit-d-bar: the draws are solved at the input's D̄",
        )
        .into());
    }
    Ok(())
}

/// Solves the draws at the hematocrits that solved and puts each one's report into its summary
/// (`uncertainty`, with the seed).
fn sample_uncertainty(
    input: &TheoryInput,
    predictions: &[Prediction],
    request: &UncertaintyRequest,
    summaries: &mut Value,
) -> Result<Vec<HtUncertainty>, Failure> {
    let hts: Vec<f64> = predictions.iter().map(|p| p.summary.ht).collect();
    let start = Instant::now();
    let reports = uncertainty::propagate(input, &hts, input.d_bar, request)?;
    let seconds = start.elapsed().as_secs_f64();
    let items: Vec<&mut Value> = match summaries {
        Value::Array(items) => items.iter_mut().collect(),
        one => vec![one],
    };
    for (item, r) in items.into_iter().zip(&reports) {
        item["uncertainty"] = profile_output::uncertainty_summary(r, request.seed, seconds);
    }
    Ok(reports)
}

/// The ten parameters with the largest share of l's variance (or, without stated uncertainties,
/// the largest |∂l/∂p|), per hematocrit.
fn print_sensitivities(all: &[HtSensitivity]) {
    for s in all {
        // With stated uncertainties, the entries by their share (the lift law's is joint, above);
        // without, every parameter by its derivative.
        let mut order: Vec<&ParameterSensitivity> = s
            .parameters
            .iter()
            .filter(|p| s.lift_share.is_none() || p.share.is_some())
            .collect();
        let key = |p: &ParameterSensitivity| match p.share {
            Some(share) => share[0],
            None => p.derivative[0].abs(),
        };
        order.sort_by(|a, b| key(b).total_cmp(&key(a)));
        let sd = s.linear_sd.map_or(String::new(), |sd| {
            format!(", linearized σ_l {:.4} a", sd[0])
        });
        let lift = s.lift_share.map_or(String::new(), |l| {
            format!(", the lift law's share {:.1} %", 100.0 * l[0])
        });
        println!("Ht {:.3}: l {:.4} a{sd}{lift}", s.ht, s.quantities[0]);
        for p in order.iter().take(10) {
            let share = p.share.map_or(String::new(), |sh| {
                format!(", share {:.1} %", 100.0 * sh[0])
            });
            println!(
                "         ∂l/∂{} = {:+.4e} (value {:.4}{share})",
                p.parameter, p.derivative[0], p.value
            );
        }
    }
}

fn print_intervals(reports: &[HtUncertainty]) {
    for r in reports {
        let failed: Vec<String> = r
            .failed
            .iter()
            .map(|f| format!("{} × {}", f.count, f.cause))
            .collect();
        let failed = if failed.is_empty() {
            String::new()
        } else {
            format!(" (failed: {})", failed.join(", "))
        };
        println!(
            "Ht {:.3}: {} of {} draws solved{failed}",
            r.ht, r.solved, r.draws
        );
        let Some(q) = &r.quantities else { continue };
        let show = |name: &str, iv: &Interval, unit: &str| {
            println!(
                "         {name}: median {:.4}{unit}, 90 % interval [{:.4}, {:.4}]{unit}",
                iv.median, iv.low, iv.high
            );
        };
        show("cell-free layer", &q.cfl_thickness_a, " a");
        show("cell-free layer", &q.cfl_thickness_um, " µm");
        show("centerline φ", &q.centerline_phi, "");
        if let Some(iv) = &q.trace_peak_z_a {
            show("trace peak at", iv, " a");
        }
        if let Some(iv) = &q.trace_peak_relative {
            show("trace peak", iv, " × mean");
        }
        if let Some(iv) = &q.trace_wall_ratio {
            show("near-wall (200 nm) trace", iv, " × mean");
        }
    }
}

fn print_profiles(predictions: &[Prediction], summaries: &Value, out: &Path, json: bool) {
    if json {
        println!("{summaries}");
        // stdout is the JSON; the warnings go to stderr beside it.
        for w in predictions.iter().flat_map(|p| &p.summary.warnings) {
            eprintln!("warning: {w}");
        }
        return;
    }
    for p in predictions {
        let s = &p.summary;
        println!(
            "Ht {:.3}: cell-free layer {:.3} a ({:.2} µm), centerline φ {:.4}, D̄ {:.4}, {} Newton iterations",
            s.ht, s.cfl_thickness_a, s.cfl_thickness_um, s.centerline_phi, s.d_bar, s.newton_iterations
        );
        if let (Some(z), Some(w)) = (s.trace_peak_z_a, s.trace_wall_ratio) {
            println!(
                "         trace peak at {z:.3} a, near-wall (200 nm) concentration {w:.3} × mean"
            );
        }
        for w in &s.warnings {
            println!("         warning: {w}");
        }
    }
    println!("wrote {}", out.display());
}

/// Exit code of `hemoflux profile` when some hematocrits solved (and were written) and others did not.
const PARTIAL_EXIT: u8 = 3;

fn bim_solve(path: &Path, json: bool) -> Result<(), Failure> {
    use hemoflux_core::bim::spec::BimSpec;
    let text = std::fs::read_to_string(path).map_err(|e| io_failure(path, e))?;
    let spec = BimSpec::from_json(&text).map_err(|e| Failure {
        code: 2,
        message: e.to_string(),
    })?;
    let report = spec.solve().map_err(|e| Failure {
        code: if e.field == "solve" { 1 } else { 2 },
        message: e.to_string(),
    })?;
    if json {
        return print_pretty_json(&report);
    }
    let v = |x: [f64; 3]| format!("({:.6}, {:.6}, {:.6})", x[0], x[1], x[2]);
    println!("| body | force | torque | velocity | angular velocity |");
    println!("|---|---|---|---|---|");
    for (k, b) in report.bodies.iter().enumerate() {
        println!(
            "| {k} | {} | {} | {} | {} |",
            v(b.force),
            v(b.torque),
            v(b.velocity),
            v(b.angular_velocity)
        );
    }
    println!(
        "{} unknowns, {} solves, {} GMRES iterations, {:.2} s",
        report.unknowns, report.solves, report.iterations, report.seconds
    );
    Ok(())
}

impl ShearArgs {
    fn integrator(&self) -> hemoflux_core::bim::cell::Integrator {
        use hemoflux_core::bim::cell::Integrator;
        match self.dt {
            Some(dt) => Integrator::Ros2 {
                mobility: self.mobility,
                dt,
            },
            None => Integrator::Heun,
        }
    }
}

pub(crate) fn print_pretty_json(value: &impl serde::Serialize) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Failure {
        code: 1,
        message: e.to_string(),
    })?;
    println!("{text}");
    Ok(())
}

fn stretch(force_pn: f64, c: f64, level: u32, bending: f64, json: bool) -> Result<(), Failure> {
    use hemoflux_core::membrane::stretch::{Stretch, StretchError};
    let report = Stretch {
        force_pn,
        c,
        level,
        bending,
        ..Stretch::default()
    }
    .run()
    .map_err(|e| Failure {
        code: if matches!(e, StretchError::Input { .. }) {
            2
        } else {
            1
        },
        message: e.to_string(),
    })?;
    if json {
        return print_pretty_json(&report);
    }
    println!(
        "axial_um {:.4}\ntransverse_um {:.4}",
        report.axial_um, report.transverse_um
    );
    println!(
        "(rest {:.3} µm; ΔA/A {:.2e}, ΔV/V {:.1e}; {} contact vertices per bead, {} vertices; {} iterations, residual {:.1e}; {:.2} s)",
        report.rest_axial_um, report.area_change, report.volume_change, report.contact_vertices, report.vertices, report.iterations, report.residual, report.seconds
    );
    Ok(())
}

fn capsule_shear(law: MembraneLaw, c: Option<f64>, a: &ShearArgs) -> Result<(), Failure> {
    use hemoflux_core::bim::cell::CellRun;
    use hemoflux_core::membrane::Law;
    let law = match (law, c) {
        (MembraneLaw::Skalak, c) => Law::Skalak {
            gs: 1.0,
            c: c.unwrap_or(1.0),
        },
        (MembraneLaw::NeoHookean, None) => Law::NeoHookean { es: 3.0 },
        (MembraneLaw::NeoHookean, Some(_)) => {
            return Err(Failure {
                code: 2,
                message: "c: only the Skalak law has an area parameter".into(),
            })
        }
    };
    cell_run(
        CellRun {
            integrator: a.integrator(),
            ..CellRun::capsule(law, a.ca, a.level, a.strain, a.cfl)
        },
        a.json,
    )
}

fn cell_run(run: hemoflux_core::bim::cell::CellRun, json: bool) -> Result<(), Failure> {
    let report = run.run().map_err(|e| Failure {
        code: match e {
            hemoflux_core::bim::cell::CellError::Input { .. } => 2,
            _ => 1,
        },
        message: e.to_string(),
    })?;
    if json {
        return print_pretty_json(&report);
    }
    let s = &report.last;
    println!(
        "taylor_d {:.6}\ninclination_rad {:.6}\narea_change {:.3e}\nvolume_change {:.3e}\nsteps {}\nseconds {:.2}",
        s.taylor_d, s.inclination_rad, s.area_change, s.volume_change, report.steps, report.seconds
    );
    println!(
        "(dt {:.3e}, {} vertices, D changed by {:.2e} over the last strain unit; largest |ΔA/A| {:.2e}, |ΔV/V| {:.2e}, step estimate / h_min {:.1e}, volume correction / h_min {:.1e})",
        report.dt, report.vertices, report.d_change_last_unit, report.max_area_change, report.max_volume_change, report.max_step_estimate, report.max_volume_correction
    );
    println!(
        "(smallest triangle angle {:.1}° at the end, {:.1}° at rest)",
        report.min_angle_deg, report.rest_min_angle_deg
    );
    if let Some(p) = report.revolution_period {
        println!("revolution_period {p:.4} (a rim marker about the centroid, in 1/γ̇)");
    }
    Ok(())
}

fn validate(
    level: u32,
    json: bool,
    run: fn(u32) -> Result<Vec<hemoflux_core::bim::reference::Case>, String>,
) -> Result<(), Failure> {
    if !(1..=4).contains(&level) {
        return Err(Failure {
            code: 2,
            message: format!("level: must lie in 1..=4, got {level}"),
        });
    }
    let cases = run(level).map_err(|e| Failure {
        code: 1,
        message: e.to_string(),
    })?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&cases).map_err(|e| Failure {
                code: 1,
                message: e.to_string()
            })?
        );
        return Ok(());
    }
    println!("| case | reference | computed | relative error | level | seconds |");
    println!("|---|---|---|---|---|---|");
    for c in &cases {
        println!(
            "| {} | {:.6} | {:.6} | {:.2e} | {} | {:.2} |",
            c.case, c.reference, c.computed, c.relative_error, c.level, c.seconds
        );
    }
    Ok(())
}
