//! Command-line interface: argument parsing, progress display, exit codes.
//!
//! Exit codes: 0 success, 1 a computation failed, 2 bad input or arguments.

use crate::mesh::load::{load_mesh, parse_material};
use crate::modal::{ModalRequest, format_table, run_modal};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

/// rotorcms: reduced-order rotordynamics by component mode synthesis.
#[derive(Parser, Debug)]
#[command(name = "rotorcms", version, about, long_about = None)]
pub struct Cli {
    /// Subcommand; without one, the default study runs on the embedded default model.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Modal analysis of one part (.inp, .msh or part .toml).
    Modal {
        /// Mesh or part file.
        mesh: PathBuf,
        /// Number of elastic modes.
        #[arg(long)]
        modes: Option<usize>,
        /// All modes below this frequency (Hz).
        #[arg(long)]
        fmax: Option<f64>,
        /// Material E,nu,rho (Pa, -, kg/m^3) for meshes without one (or to override).
        #[arg(long)]
        material: Option<String>,
        /// C3D20R mass integration: `reduced` (2x2x2, CalculiX; default for .inp) or `full`
        /// (3x3x3, Abaqus).
        #[arg(long)]
        c3d20r_mass: Option<String>,
        /// Write the report as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the mesh with mode shapes as VTU (ParaView).
        #[arg(long)]
        vtu: Option<PathBuf>,
        /// Write wireframe PNGs of the first modes into this directory.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Quality checks of a mesh: elements, Jacobians, unused nodes, empty sets, connectivity.
    Check {
        /// Mesh or part file.
        mesh: PathBuf,
        /// Material E,nu,rho for meshes without one.
        #[arg(long)]
        material: Option<String>,
    },
    /// Reduce parts to Craig-Bampton superelements (several inputs run in parallel).
    Reduce {
        /// Meshes, part TOMLs or reduction recipes.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Interface NAME=KIND:SET (KIND rbe3|rbe2|nodes; SET a node set, cylinder(r=..,z=a..b) or plane(x=..)).
        #[arg(long = "interface")]
        interfaces: Vec<String>,
        /// Number of fixed-interface modes.
        #[arg(long, conflicts_with = "fcut")]
        modes: Option<usize>,
        /// Cutoff frequency of the fixed-interface modes (Hz).
        #[arg(long)]
        fcut: Option<f64>,
        /// Clamp this node set before reducing (and in --verify).
        #[arg(long)]
        clamp: Option<String>,
        /// Material E,nu,rho for meshes without one.
        #[arg(long)]
        material: Option<String>,
        /// Also write the superelement to this file (one input only).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the report(s) as JSON (an object for one input, an array for several).
        #[arg(long)]
        json: Option<PathBuf>,
        /// Compare reduced and full-model frequencies.
        #[arg(long)]
        verify: bool,
        /// Cache directory of superelements.
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
        /// Interface whose reference node defines the floating frame (enables stress stiffening).
        #[arg(long)]
        frame: Option<String>,
    },
    /// Universal File Format tools.
    Uff {
        /// What to do.
        #[command(subcommand)]
        action: UffAction,
    },
    /// Modal identification (pLSCF + LSFD) from FRFs in a UFF file.
    Identify {
        /// UFF file with dataset 58 FRFs.
        frf: PathBuf,
        /// Frequency band LO:HI (Hz).
        #[arg(long)]
        band: Option<String>,
        /// Highest model order of the stabilization diagram.
        #[arg(long, default_value_t = 40)]
        order: usize,
        /// Write the identified modes as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the stabilization diagram as PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Correlate a model (part TOML or system file) with measured modes (UFF 55/58 or a TOML table).
    Correlate {
        /// Part definition or system file (.toml).
        model: PathBuf,
        /// Measured modes.
        #[arg(long)]
        measured: PathBuf,
        /// System models: map of the UFF's measured DOFs to the system sensors (TOML
        /// `[[map]] node, direction, sensor`, or only `tolerance`); default: by position.
        #[arg(long)]
        map: Option<PathBuf>,
        /// Superelement cache (system models).
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
    },
    /// Update model parameters against measured modes (Levenberg-Marquardt).
    Update {
        /// Part definition (.toml).
        model: PathBuf,
        /// Measured modes.
        #[arg(long)]
        measured: PathBuf,
        /// Parameters with bounds (TOML).
        #[arg(long)]
        params: PathBuf,
        /// Write the result as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Superelement cache (system models).
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
        /// System models: map of the UFF's measured DOFs to the system sensors (TOML
        /// `[[map]] node, direction, sensor`, or only `tolerance`); default: by position.
        #[arg(long)]
        map: Option<PathBuf>,
    },
    /// Diagnose the sim-to-real gap of a part: where the model departs from the measurement,
    /// which unmodelled effect explains it, how far the gap shrinks.
    Diagnose {
        /// Part definition (.toml) or mesh (.inp with *MATERIAL, *ELASTIC, *DENSITY, *SOLID SECTION).
        model: PathBuf,
        /// Measured modes (TOML table with types, optional `mass_kg`; or UFF 55/58); for a system
        /// file also run-up time data (runup.csv, its directory, or a UFF of time responses).
        #[arg(long)]
        measured: PathBuf,
        /// Candidate effects, comma-separated (default: all part-level effects).
        #[arg(long)]
        effects: Option<String>,
        /// Stated measurement noise of the frequencies, percent (1 sigma; default 0.5).
        #[arg(long)]
        noise_pct: Option<f64>,
        /// Run-up data: stated calibration uncertainty of each sensor, percent (1 sigma gain
        /// error; one gain per sensor is fitted with this prior; 0: none fitted; default 1).
        #[arg(long)]
        calibration_pct: Option<f64>,
        /// Write the diagnosis as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write gap.png and ranking.png into this directory.
        #[arg(long)]
        plots: Option<PathBuf>,
        /// Cache directory of superelements (system models).
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
    },
    /// Withheld-effect benchmark of the part-level diagnosis.
    DiagnoseBench {
        /// Number of drawn cases.
        #[arg(long, default_value_t = 12)]
        cases: usize,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// How the measurement is made: `frf` (FRFs synthesized at 30 triaxial points with
        /// 0.5 % noise and 1 % calibration errors, identified by pLSCF + LSFD) or `modes`
        /// (truth frequencies with 0.5 % noise and the truth's types).
        #[arg(long, default_value = "frf")]
        setting: String,
        /// Refinement of the truth mesh (default: the diagnosed refinement + 1).
        #[arg(long)]
        truth_refinement: Option<usize>,
        /// Part level: diagnose only these case numbers (comma-separated); the others are
        /// drawn and measured but not diagnosed, so a case is the same as in a full run.
        #[arg(long, value_delimiter = ',')]
        only: Option<Vec<usize>>,
        /// Write the cases and the confusion matrix as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Benchmark the system-level diagnosis at rest on this system file instead (truth:
        /// its parts reduced with 1.5 x the cut-off, one drawn connector effect or none).
        #[arg(long)]
        system: Option<PathBuf>,
        /// Cache directory of superelements (with --system).
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
        /// With --system: benchmark the run-up diagnosis instead (truth: the free-spin
        /// nonlinear run-up of the 1.5 x cut-off machine with one drawn effect among
        /// imbalance, misalignment, bearing_damping, drive_compliance, or none).
        #[arg(long)]
        runup: bool,
    },
    /// Modes at rest of a system (connectors linearized at their working points), with
    /// types and energy shares.
    Modes {
        /// System file (.toml).
        system: PathBuf,
        #[command(flatten)]
        sys: SystemArgs,
        /// Write the modes as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write wireframe pictures of the first modes into this directory.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Campbell diagram: complex modes over speed, whirl, critical speeds.
    Campbell {
        /// System file (.toml).
        system: PathBuf,
        /// Reference speeds FROM:TO:N (rpm).
        #[arg(long)]
        speeds: String,
        /// Rotor (spinning frame) whose speed is the x axis (default: the model's reference).
        #[arg(long)]
        reference: Option<String>,
        #[command(flatten)]
        sys: SystemArgs,
        /// Write the diagram as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the diagram as PNG.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// FRF between two sensors by modal superposition.
    Frf {
        /// System file (.toml).
        system: PathBuf,
        /// Input sensor (force at its point along its direction).
        #[arg(long = "in")]
        input: String,
        /// Output sensor.
        #[arg(long = "out")]
        output: String,
        /// receptance, mobility or accelerance.
        #[arg(long, default_value = "receptance")]
        kind: String,
        /// Highest frequency (Hz), default the model's f_max_hz.
        #[arg(long)]
        fmax: Option<f64>,
        /// Frequency points.
        #[arg(long, default_value_t = 2000)]
        points: usize,
        /// Reference speed (rpm) of the FRF.
        #[arg(long, default_value_t = 0.0)]
        rpm: f64,
        /// Also compute the FRF without these connectors (e.g. the hand), as overlay.
        #[arg(long = "compare-without")]
        compare_without: Vec<String>,
        #[command(flatten)]
        sys: SystemArgs,
        /// Write the FRF as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write magnitude and phase as PNG.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Linear run-up in the system's modal coordinates (commanded speed ramp, imbalance and
    /// tumble loads): time histories, order analysis, waterfall, orbit, runup.json.
    Runup {
        /// System file (.toml).
        system: PathBuf,
        #[command(flatten)]
        ramp: RampArgs,
        /// Output directory.
        #[arg(long, default_value = "runup")]
        out: PathBuf,
        /// Nonlinear run-up: connectors marked `nonlinear = true` on their laws, the spin as a
        /// free DOF driven through the `drive` connector (speed drop), reduced basis of modes
        /// at rest plus static connector modes.
        #[arg(long)]
        nonlinear: bool,
        /// With --nonlinear: further connectors to evaluate nonlinearly (comma separated).
        #[arg(long, value_delimiter = ',')]
        nonlinear_connectors: Vec<String>,
        /// With --nonlinear: the spin follows the commanded profile even with a drive.
        #[arg(long)]
        prescribed_speed: bool,
        /// Constant-speed hold after the ramp (s).
        #[arg(long, default_value_t = 0.0)]
        hold: f64,
        #[command(flatten)]
        sys: SystemArgs,
    },
    /// In-situ balancing (dissertation 7.2.1): linear run-ups as is and with a trial mass at
    /// the crown rim give the imbalance from the 1x phasor at the first resonance (absolute
    /// angle reference); a third run-up with the balancing mass checks that the first
    /// resonance is gone: balance.json, balancing.png.
    Balance {
        /// System file (.toml).
        system: PathBuf,
        /// Imbalance (`[[imbalance]] name`) giving the plane and rim radius, default the first.
        #[arg(long)]
        imbalance: Option<String>,
        /// Trial mass (kg) at the rim radius.
        #[arg(long, default_value_t = 0.001)]
        trial_mass: f64,
        /// Trial mass angle (deg) from the plane's x axis (global x projected).
        #[arg(long, default_value_t = 0.0)]
        trial_angle: f64,
        /// Secant steps after the trial run (one run-up each).
        #[arg(long, default_value_t = 2)]
        iterations: usize,
        #[command(flatten)]
        ramp: RampArgs,
        /// Output directory.
        #[arg(long, default_value = "balance")]
        out: PathBuf,
        /// Balance on nonlinear run-ups (free spin through the drive) instead of the linear one.
        #[arg(long)]
        nonlinear: bool,
        /// With --nonlinear: connectors evaluated nonlinearly (comma separated), e.g. chuck_clamp.
        #[arg(long, value_delimiter = ',')]
        nonlinear_connectors: Vec<String>,
        #[command(flatten)]
        sys: SystemArgs,
    },
    /// Simulated hammer test by nonlinear time integration: a force pulse at a sensor point,
    /// H1 FRFs of every sensor, one run per force (the FRF of a nonlinear model changes with
    /// the force): hammer.json, CSVs, hammer_frf_<sensor>.png.
    Hammer {
        /// System file (.toml).
        system: PathBuf,
        /// Sensor whose point and direction take the hit.
        #[arg(long)]
        at: String,
        /// Peak force(s) of the hit (N), comma separated.
        #[arg(long, value_delimiter = ',', required = true)]
        force: Vec<f64>,
        /// Pulse duration (s), default 0.25 / f_max.
        #[arg(long)]
        width: Option<f64>,
        /// Constant reference speed (rpm).
        #[arg(long, default_value_t = 0.0)]
        rpm: f64,
        /// Record length (s).
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        /// Time step (s), default 1 / (20 f_max).
        #[arg(long)]
        dt: Option<f64>,
        /// Further connectors to evaluate nonlinearly (comma separated).
        #[arg(long, value_delimiter = ',')]
        nonlinear_connectors: Vec<String>,
        /// Exponential window time constant (s), default a quarter of the record; 0: none.
        #[arg(long)]
        exp_tau: Option<f64>,
        /// Output directory.
        #[arg(long, default_value = "hammer")]
        out: PathBuf,
        #[command(flatten)]
        sys: SystemArgs,
    },
    /// Static virtual experiment: a force ramped at a sensor point (along its direction) with
    /// attachments held to ground, on the nonlinear model at rest: static.json, static.png.
    Static {
        /// System file (.toml).
        system: PathBuf,
        /// Sensor whose point and direction take the force.
        #[arg(long)]
        at: String,
        /// Largest force (N).
        #[arg(long)]
        force: f64,
        /// Load steps.
        #[arg(long, default_value_t = 40)]
        steps: usize,
        /// Attachments held to ground ("part.interface" or rigid body), comma separated.
        #[arg(long, value_delimiter = ',')]
        hold: Vec<String>,
        /// Further connectors to evaluate nonlinearly (comma separated).
        #[arg(long, value_delimiter = ',')]
        nonlinear_connectors: Vec<String>,
        /// Output directory.
        #[arg(long, default_value = "static")]
        out: PathBuf,
        #[command(flatten)]
        sys: SystemArgs,
    },
    /// Parameter study on a system file: variants in parallel, resumable results, CSV, plots;
    /// on a Slurm cluster with --slurm (job scripts), --shard I/N (one shard) and --merge DIR.
    Study {
        /// Study file (.toml); with --merge it is read from DIR/study.json when omitted.
        study: Option<PathBuf>,
        /// Results folder (default plots/study_<name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Variants solved at the same time (default: all cores; with --slurm: CPUs per task).
        #[arg(long)]
        threads: Option<usize>,
        /// Cache directory of superelements.
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
        /// Run one shard I/N of the design (1 <= I <= N) into OUT/shards/I_of_N/.
        #[arg(long)]
        shard: Option<String>,
        /// Write Slurm job scripts into OUT/slurm/ (cache job, shard array, merge job).
        #[arg(long)]
        slurm: bool,
        /// Number of array tasks for --slurm (default min(variants, 16)).
        #[arg(long)]
        shards: Option<usize>,
        /// Slurm partition for --slurm.
        #[arg(long)]
        partition: Option<String>,
        /// Slurm time limit per task for --slurm, e.g. 01:00:00.
        #[arg(long)]
        time: Option<String>,
        /// With --slurm: submit the jobs (sbatch) right away.
        #[arg(long)]
        submit: bool,
        /// Merge the shard results of this results folder into results.csv/jsonl.
        #[arg(long)]
        merge: Option<PathBuf>,
        /// Only build every superelement the design needs (the Slurm cache job).
        #[arg(long)]
        warm_cache: bool,
    },
    /// Report of a system (and optionally a study): PNG pages and an index.html.
    Report {
        /// System file (.toml).
        system: PathBuf,
        /// Study file whose plots are added (run, or resumed, into OUT/study/).
        #[arg(long)]
        study: Option<PathBuf>,
        /// Measured FRFs (UFF dataset 58) to identify and compare with the model's modes.
        #[arg(long)]
        measured: Option<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Cache directory of superelements.
        #[arg(long, default_value = "reductions/cache")]
        cache: PathBuf,
        /// Duration of the run-up ramp over the operating range (s).
        #[arg(long, default_value_t = 10.0)]
        runup_duration: f64,
    },
    /// Generate a part from its TOML definition and write it as .inp, .vtu or a .png picture.
    Mesh {
        /// Part definition (.toml).
        part: PathBuf,
        /// Output file (.inp or .vtu).
        #[arg(long)]
        out: PathBuf,
        /// Refinement factor on all element counts.
        #[arg(long)]
        refine: Option<usize>,
    },
}

/// The commanded speed ramp of the run-up commands (`runup`, `balance`).
#[derive(clap::Args, Debug, Clone)]
pub struct RampArgs {
    /// Start speed of the reference rotor (rpm), default the model's speed range start.
    #[arg(long)]
    from: Option<f64>,
    /// End speed (rpm), default the model's speed range end.
    #[arg(long)]
    to: Option<f64>,
    /// Ramp duration (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Time step (s), default 1 / (20 f_max).
    #[arg(long)]
    dt: Option<f64>,
}

/// Options shared by the system commands.
#[derive(clap::Args, Debug, Clone)]
pub struct SystemArgs {
    /// Variant of the model (connectors tagged with other variants are left out).
    #[arg(long)]
    pub variant: Option<String>,
    /// Leave out these connectors (e.g. --without hand_arm).
    #[arg(long)]
    pub without: Vec<String>,
    /// Include centrifugal stress stiffening (overrides the file).
    #[arg(long)]
    pub stress_stiffening: bool,
    /// System modes used for Campbell and FRF (overrides the file).
    #[arg(long)]
    pub modes: Option<usize>,
    /// Cache directory of superelements.
    #[arg(long, default_value = "reductions/cache")]
    pub cache: PathBuf,
    /// Edit the system file before loading: PATH=VALUE with the study parameter paths, e.g.
    /// `--set connector.chuck_clamp.preload=2500 --set imbalance.crown.mass=0.01` (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
}

impl SystemArgs {
    fn options(&self) -> crate::system::commands::SystemOptions {
        crate::system::commands::SystemOptions {
            cache_dir: self.cache.clone(),
            variant: self.variant.clone(),
            without: self.without.clone(),
            stress_stiffening: if self.stress_stiffening { Some(true) } else { None },
            modes: self.modes,
            set: self.set.clone(),
        }
    }
}

/// `rotorcms uff ...`
#[derive(Subcommand, Debug)]
pub enum UffAction {
    /// Print what a UFF file holds.
    Info {
        /// The file.
        file: PathBuf,
    },
    /// Convert a UFF file to CSV files (one per function, nodes, modes).
    Convert {
        /// The file.
        file: PathBuf,
        /// Output directory.
        #[arg(long)]
        csv: PathBuf,
    },
}

/// Run the CLI with `args` (including the program name); returns the exit code.
pub fn run(args: Vec<std::ffi::OsString>) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let result = match cli.command {
        None => crate::default_job::run(),
        Some(cmd) => dispatch(cmd),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<crate::error::InputError>().is_some() { 2 } else { 1 }
        }
    }
}

/// A spinner on stderr that shows the current stage; hidden when stderr is not a terminal.
pub fn stage_spinner() -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}

fn material_arg(m: &Option<String>) -> anyhow::Result<Option<crate::mesh::Material>> {
    Ok(match m {
        Some(t) => Some(parse_material(t)?),
        None => None,
    })
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    crate::atomic_write::write_atomic(path, text.as_bytes())
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
}

/// Attach the file to entity errors (e.g. an inverted element found during assembly), so every
/// input error names its file.
fn name_file(path: &Path) -> impl Fn(anyhow::Error) -> anyhow::Error + '_ {
    move |e| match e.downcast::<crate::error::InputError>() {
        Ok(crate::error::InputError::Entity(m)) => crate::error::InputError::in_file(path, m).into(),
        Ok(other) => other.into(),
        Err(e) => e,
    }
}

fn dispatch(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Study { study, out, threads, cache, shard, slurm, shards, partition, time, submit, merge, warm_cache } => crate::study::study_main(&crate::study::StudyArgs {
            study,
            out,
            threads,
            cache,
            shard,
            slurm,
            submit,
            slurm_options: crate::study::cluster::SlurmOptions { shards, partition, time, cpus_per_task: 1 },
            merge,
            warm_cache,
        }),
        Command::Report { system, study, measured, out, cache, runup_duration } => {
            crate::report::report_command(&crate::report::ReportOptions { system, study, measured, out, cache, runup_s: runup_duration }).map(|_| ())
        }
        Command::Modes { system, sys, json, png } => {
            crate::system::commands::modes_command(&system, &sys.options(), json.as_deref(), png.as_deref()).map(|_| ())
        }
        Command::Campbell { system, speeds, reference, sys, json, png } => {
            crate::system::commands::campbell_command(&system, &sys.options(), &speeds, reference.as_deref(), json.as_deref(), png.as_deref()).map(|_| ())
        }
        Command::Frf { system, input, output, kind, fmax, points, rpm, compare_without, sys, json, png } => {
            crate::system::commands::frf_command(&system, &sys.options(), &input, &output, &kind, fmax, points, rpm, &compare_without, json.as_deref(), png.as_deref())
        }
        Command::Runup { system, ramp: RampArgs { from, to, duration, dt }, out, nonlinear, nonlinear_connectors, prescribed_speed, hold, sys } => {
            let mut solved = crate::system::commands::solve(&system, &sys.options(), &|m: &str| eprintln!("{m}"))?;
            let opts = crate::system::runup::RunupOptions { from_rpm: from, to_rpm: to, duration_s: duration, hold_s: hold, dt, ..Default::default() };
            if nonlinear {
                let nopts = crate::system::nonlinear::NonlinearOptions { runup: opts, nonlinear_connectors, prescribed_speed, ..Default::default() };
                let (s, r) = crate::system::nonlinear::run_nonlinear_runup(&mut solved, &nopts, &out)?;
                println!("{}", crate::system::nonlinear::format_summary(&s, &r));
                return Ok(());
            }
            if !nonlinear_connectors.is_empty() || prescribed_speed {
                return Err(crate::error::InputError::Entity("--nonlinear-connectors and --prescribed-speed need --nonlinear".into()).into());
            }
            let s = crate::system::runup::run_runup(&solved, &opts, &out)?;
            println!("{}", crate::system::runup::format_summary(&s));
            Ok(())
        }
        Command::Balance { system, imbalance, trial_mass, trial_angle, iterations, ramp: RampArgs { from, to, duration, dt }, out, nonlinear, nonlinear_connectors, sys } => {
            if !nonlinear && !nonlinear_connectors.is_empty() {
                return Err(crate::error::InputError::Entity("--nonlinear-connectors needs --nonlinear".into()).into());
            }
            let so = sys.options();
            let mut solved = crate::system::commands::solve(&system, &so, &|m: &str| eprintln!("{m}"))?;
            let runup = crate::system::runup::RunupOptions { from_rpm: from, to_rpm: to, duration_s: duration, dt, plots: false, ..Default::default() };
            let o = crate::system::balance::BalanceOptions { runup, imbalance, trial_mass_kg: trial_mass, trial_angle_deg: trial_angle, iterations, plots: true, nonlinear: nonlinear.then(|| crate::system::nonlinear::NonlinearOptions { nonlinear_connectors, ..Default::default() }) };
            let r = crate::system::balance::balance(&mut solved, &so, &o, &out)?;
            println!("{}", crate::system::balance::format_report(&r));
            Ok(())
        }
        Command::Hammer { system, at, force, width, rpm, duration, dt, nonlinear_connectors, exp_tau, out, sys } => {
            let exp_tau_s = match exp_tau {
                None => Some(0.25 * duration),
                Some(t) if t > 0.0 => Some(t),
                Some(_) => None,
            };
            let mut solved = crate::system::commands::solve(&system, &sys.options(), &|m: &str| eprintln!("{m}"))?;
            let o = crate::system::nonlinear::HammerOptions { at, forces_n: force, width_s: width, rpm, duration_s: duration, dt, nonlinear_connectors, exp_tau_s, plots: true };
            let (peaks, v) = crate::system::nonlinear::run_hammer(&mut solved, &o, &out)?;
            for p in &peaks {
                println!("  hit {:>8.1} N  {:<12} largest |H1| {:.3e} m/N at {:.2} Hz", p.force_n, p.sensor, p.peak_m_per_n, p.peak_hz);
            }
            if let Some(files) = v["files"].as_array() {
                for f in files {
                    println!("  wrote {}", f.as_str().unwrap_or(""));
                }
            }
            println!("  wrote {}", out.join("hammer.json").display());
            Ok(())
        }
        Command::Static { system, at, force, steps, hold, nonlinear_connectors, out, sys } => {
            let mut solved = crate::system::commands::solve(&system, &sys.options(), &|m: &str| eprintln!("{m}"))?;
            let o = crate::system::nonlinear_static::StaticOptions { at, force_n: force, steps, hold, nonlinear_connectors, plots: true };
            let c = crate::system::nonlinear_static::run_static(&mut solved, &o, &out)?;
            let n = c.force_n.len() - 1;
            println!("  {} at {} N: deflection {:.4e} m; tangent stiffness first {:.4e} N/m, last {:.4e} N/m; {} Newton iterations", c.sensor, c.force_n[n], c.deflection_m[n], c.stiffness_n_per_m.first().copied().unwrap_or(f64::NAN), c.stiffness_n_per_m.last().copied().unwrap_or(f64::NAN), c.iterations.iter().sum::<usize>());
            for f in &c.files {
                println!("  wrote {f}");
            }
            Ok(())
        }
        Command::Modal { mesh, modes, fmax, material, c3d20r_mass, json, vtu, png } => {
            let mat = material_arg(&material)?;
            let mut loaded = load_mesh(&mesh, mat.as_ref())?;
            if let Some(c) = c3d20r_mass {
                loaded.mesh.c3d20r_mass = match c.to_ascii_lowercase().as_str() {
                    "full" => crate::mesh::C3d20rMass::Full,
                    "reduced" => crate::mesh::C3d20rMass::Reduced,
                    _ => return Err(crate::error::InputError::Entity(format!("--c3d20r-mass '{c}': expected full or reduced")).into()),
                };
            }
            for w in &loaded.warnings {
                eprintln!("note: {w}");
            }
            let modes = match (modes, fmax) {
                (None, None) => Some(loaded.requested_modes.map(|n| n.saturating_sub(if loaded.fixed_dofs.is_empty() { 6 } else { 0 })).unwrap_or(10).max(1)),
                (m, _) => m,
            };
            if let Some(f) = fmax {
                if !(f > 0.0) {
                    return Err(crate::error::InputError::Entity(format!("--fmax {f}: must be > 0 Hz")).into());
                }
            }
            let pb = stage_spinner();
            let (report, shapes) = run_modal(
                &loaded.mesh,
                &loaded.fixed_dofs,
                &ModalRequest { modes, fmax_hz: fmax },
                &|s| pb.set_message(s.to_string()),
            )
            .map_err(name_file(&mesh))?;
            pb.finish_and_clear();
            print!("{}", format_table(&report));
            if let Some(p) = json {
                write_json(&p, &report)?;
                println!("wrote {}", p.display());
            }
            if let Some(p) = vtu {
                crate::modal::write_modes_vtu(&loaded.mesh, &report, &shapes, &p)?;
                println!("wrote {}", p.display());
            }
            if let Some(dir) = png {
                std::fs::create_dir_all(&dir)?;
                for (m, u) in report.modes.iter().zip(&shapes.shapes).take(6) {
                    let p = dir.join(format!("mode_{:02}.png", m.index));
                    let title = format!("mode {}: {:.1} Hz, {}", m.index, m.frequency_hz, shapes.types[m.index - 1].label());
                    crate::plot::mode_shape::plot_mode_shape(&loaded.mesh, u, &title, &p, 0.08)?;
                    println!("wrote {}", p.display());
                }
            }
            if let Some(s) = &report.sturm {
                if !s.ok {
                    anyhow::bail!("Sturm check failed: modes may be missing");
                }
            }
            Ok(())
        }
        Command::Check { mesh, material } => {
            let mat = material_arg(&material)?;
            let loaded = load_mesh(&mesh, mat.as_ref())?;
            let q = crate::mesh::quality::check(&loaded.mesh);
            println!(
                "{}: {} nodes, {} elements ({}), {} node sets, {} element sets, {} surfaces",
                mesh.display(),
                loaded.mesh.node_count(),
                loaded.mesh.elements.len(),
                q.element_types.iter().map(|(t, n)| format!("{n} {t}")).collect::<Vec<_>>().join(", "),
                loaded.mesh.node_sets.len(),
                loaded.mesh.element_sets.len(),
                loaded.mesh.surfaces.len()
            );
            // Element Jacobians and mass: the assembly rejects inverted elements by name.
            let asm = crate::fe::assembly::assemble(&loaded.mesh).map_err(|e| name_file(&mesh)(e.into()))?;
            println!("all element Jacobians positive; mass {:.6} kg", asm.total_mass);
            let mut problems = q.problems();
            for p in crate::fe::node_jacobian::node_jacobian_problems(&loaded.mesh, 0.0).iter().take(20) {
                problems.push(format!(
                    "element {} ({}): Jacobian at local node {} is {:.3} of the element mean (tangled or inverted corner)",
                    p.element, p.kind, p.local_node, p.relative_det
                ));
            }
            for p in &problems {
                println!("problem: {p}");
            }
            if problems.is_empty() {
                println!("mesh OK");
                Ok(())
            } else {
                Err(crate::error::InputError::in_file(&mesh, format!("{} problem(s) found", problems.len())).into())
            }
        }
        Command::Reduce { inputs, interfaces, modes, fcut, clamp, material, out, json, verify, cache, frame } => {
            use rayon::prelude::*;
            if out.is_some() && inputs.len() > 1 {
                return Err(crate::error::InputError::Entity("--out needs exactly one input".into()).into());
            }
            let specs = interfaces
                .iter()
                .map(|t| crate::reduction::recipe::parse_cli_interface(t))
                .collect::<Result<Vec<_>, _>>()?;
            let opts = crate::reduction::command::ReduceOptions {
                interfaces: specs,
                modes,
                fcut_hz: fcut,
                clamp,
                material,
                verify,
                cache_dir: cache,
                frame,
            };
            let multi = indicatif::MultiProgress::new();
            let results: Vec<anyhow::Result<crate::reduction::command::ReduceReport>> = inputs
                .par_iter()
                .map(|p| {
                    let pb = multi.add(stage_spinner());
                    let name = p.display().to_string();
                    let r = crate::reduction::command::reduce_one(
                        p,
                        &opts,
                        out.as_deref(),
                        &|w| {
                            let _ = multi.println(format!("warning: {w}"));
                        },
                        &|s| pb.set_message(format!("{name}: {s}")),
                    )
                    .map(|(_, rep)| rep);
                    pb.finish_and_clear();
                    r
                })
                .collect();
            let mut reports = Vec::new();
            for r in results {
                reports.push(r?);
            }
            for r in &reports {
                println!(
                    "{}: {} boundary DOF + {} modes (fcut {:.1} Hz), mass {:.6} kg (full {:.6} kg), cache {}, {}",
                    r.part, r.boundary_dofs, r.modal_dofs, r.fcut_hz, r.mass_kg, r.mass_full_kg, r.cache, r.file
                );
                if !r.check.is_empty() {
                    println!("  {} check: mode  full [Hz]      reduced [Hz]   error", r.check_condition);
                    for (i, c) in r.check.iter().enumerate() {
                        println!("  {:>4}  {:>13.4}  {:>13.4}  {:+.3e}", i + 1, c.full_hz, c.reduced_hz, c.rel_error);
                    }
                }
            }
            if let Some(p) = json {
                if reports.len() == 1 {
                    write_json(&p, &reports[0])?;
                } else {
                    write_json(&p, &reports)?;
                }
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Uff { action } => match action {
            UffAction::Info { file } => {
                print!("{}", crate::ema::uff_info(&file)?);
                Ok(())
            }
            UffAction::Convert { file, csv } => {
                let files = crate::ema::uff_convert_csv(&file, &csv)?;
                println!("wrote {} CSV file(s) to {}", files.len(), csv.display());
                Ok(())
            }
        },
        Command::Identify { frf, band, order, json, plot } => {
            let band = match band {
                Some(b) => {
                    let bad = || crate::error::InputError::Entity(format!("--band '{b}': expected LO:HI in Hz with 0 <= LO < HI"));
                    let (lo, hi) = b.split_once(':').ok_or_else(bad)?;
                    let (lo, hi): (f64, f64) = (lo.trim().parse().map_err(|_| bad())?, hi.trim().parse().map_err(|_| bad())?);
                    if !(lo >= 0.0 && hi > lo) {
                        return Err(bad().into());
                    }
                    Some((lo, hi))
                }
                None => None,
            };
            let id = crate::ema::identify_command(&frf, band, order, json.as_deref(), plot.as_deref())?;
            println!("  mode   frequency [Hz]   damping ratio [%]");
            for (i, m) in id.modes.iter().enumerate() {
                println!("  {:>4}   {:>14.4}   {:>17.4}", i + 1, m.frequency_hz, 100.0 * m.damping_ratio);
            }
            if let Some(p) = json {
                println!("wrote {}", p.display());
            }
            if let Some(p) = plot {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Correlate { model, measured, map, cache } => {
            if crate::updating::system::is_system_file(&model)? {
                print!("{}", crate::updating::system::correlate_system_command(&model, &measured, map.as_deref(), &cache)?);
            } else {
                refuse_map_for_part(map.as_deref(), &model)?;
                print!("{}", crate::updating::correlate_command(&model, &measured)?);
            }
            Ok(())
        }
        Command::Update { model, measured, params, json, cache, map } => {
            if crate::updating::system::is_system_file(&model)? {
                keep_freed_memory();
                let r = crate::updating::system::update_system_command_mapped(&model, &measured, &params, map.as_deref(), json.as_deref(), &cache)?;
                print!("{}", crate::updating::system::format_system_update(&r));
            } else {
                refuse_map_for_part(map.as_deref(), &model)?;
                keep_freed_memory();
                let r = crate::updating::update_command(&model, &measured, &params, json.as_deref())?;
                print!("{}", crate::updating::format_update(&r));
            }
            if let Some(p) = json {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Diagnose { model, measured, effects, noise_pct, calibration_pct, json, cache, .. } if model.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) && model.is_file() && crate::updating::system::is_system_file(&model)? && crate::diagnosis::system::runup::is_runup_data(&measured) => {
            keep_freed_memory();
            let d = crate::diagnosis::system::runup::diagnose_runup_command(&model, &measured, effects.as_deref(), noise_pct, calibration_pct, json.as_deref(), &cache)?;
            print!("{}", crate::diagnosis::system::runup::format_runup_diagnosis(&d));
            if let Some(p) = json {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Diagnose { calibration_pct: Some(_), measured, .. } => Err(crate::error::InputError::Entity(format!("--calibration-pct applies to run-up time data; {} holds modes or FRFs (their calibration is in the stated noise)", measured.display())).into()),
        Command::Diagnose { model, measured, effects, noise_pct, json, plots, cache, .. } if model.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) && model.is_file() && crate::updating::system::is_system_file(&model)? => {
            let _ = plots;
            keep_freed_memory();
            let d = crate::diagnosis::system::diagnose_system_command(&model, &measured, effects.as_deref(), noise_pct, json.as_deref(), &cache)?;
            print!("{}", crate::diagnosis::system::format_system_diagnosis(&d));
            if let Some(p) = json {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Diagnose { model, measured, effects, noise_pct, json, plots, .. } => {
            let d = crate::diagnosis::diagnose_command(&model, &measured, effects.as_deref(), noise_pct, json.as_deref(), plots.as_deref())?;
            print!("{}", crate::diagnosis::format_diagnosis(&d));
            if let Some(p) = json {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::DiagnoseBench { system: Some(_), only: Some(_), .. } => {
            Err(crate::error::InputError::Entity("--only applies to the part-level bench, not with --system".into()).into())
        }
        Command::DiagnoseBench { cases, seed, json, system: Some(system), cache, runup: true, .. } => {
            keep_freed_memory();
            let b = crate::diagnosis::system::runup_bench::runup_bench_command(&system, &cache, cases, seed, json.as_deref())?;
            print!("{}", crate::diagnosis::system::runup_bench::format_runup_bench(&b));
            Ok(())
        }
        Command::DiagnoseBench { cases, seed, json, system: Some(system), cache, .. } => {
            keep_freed_memory();
            let b = crate::diagnosis::system_bench::system_bench_command(&system, &cache, cases, seed, json.as_deref())?;
            print!("{}", crate::diagnosis::system_bench::format_system_bench(&b));
            Ok(())
        }
        Command::DiagnoseBench { cases, seed, setting, truth_refinement, only, json, .. } => {
            let b = crate::diagnosis::bench::bench_command(cases, seed, &setting, truth_refinement, only, json.as_deref())?;
            print!("{}", crate::diagnosis::bench::format_bench(&b));
            Ok(())
        }
        Command::Mesh { part, out, refine } => {
            let mut def = crate::mesh::generators::read_part_toml(&part)?;
            if let Some(f) = refine {
                def = crate::mesh::generators::with_refinement(&def, f);
            }
            let mesh = crate::mesh::generators::generate(&def)?;
            write_mesh(&mesh, &out)?;
            println!("wrote {} ({} nodes, {} elements)", out.display(), mesh.node_count(), mesh.elements.len());
            Ok(())
        }
    }
}

/// Write a mesh as .inp or .vtu by the extension of `out`.
pub fn write_mesh(mesh: &crate::mesh::Mesh, out: &Path) -> anyhow::Result<()> {
    let ext = out.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "inp" => crate::mesh::inp::write_inp(mesh, out),
        "vtu" => crate::mesh::vtu::write_vtu(mesh, out, &[]),
        "png" => {
            let title = out.file_stem().map(|s| s.to_string_lossy().replace('_', " ")).unwrap_or_default();
            return crate::plot::mode_shape::plot_mesh(mesh, &title, out);
        }
        _ => {
            return Err(crate::error::InputError::in_file(out, "output must end in .inp, .vtu or .png").into());
        }
    }
    .map_err(|e| anyhow::anyhow!("writing {}: {e}", out.display()))
}

/// `--map` (measured DOFs to system sensors) has no meaning for a part model: refuse it.
fn refuse_map_for_part(map: Option<&Path>, model: &Path) -> Result<(), crate::error::InputError> {
    match map {
        Some(m) => Err(crate::error::InputError::in_file(m, format!("--map applies to system models; {} is a part definition", model.display()))),
        None => Ok(()),
    }
}

/// Keep freed memory in the process for the rest of the run instead of returning it to the
/// system (glibc: large blocks from the heap instead of their own mappings, and no trimming
/// of the heap). For commands that allocate and free the same few hundred MB over and over:
/// a system or part update's evaluations (matrices, factor, Lanczos basis, about 400 MB each) then
/// reuse pages instead of faulting in fresh zeroed ones, which took a quarter of the CPU time
/// (default machine, 53 evaluations: system time 9.3 s -> 1.3 s; the peak resident memory
/// grows from 1.35 to 1.9 GB). No effect on results; no-op off glibc.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called before the work starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
