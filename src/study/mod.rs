//! Parameter studies on a system file: a design of experiments (value lists, full factorial
//! or Latin hypercube), each variant's system file edited as a TOML tree, solved in parallel
//! over variants, with resumable results (`results.jsonl`), a CSV and plots.
//!
//! N worker threads each own a one-thread rayon pool and take variants from a shared
//! counter, so exactly N variants run at a time and each variant's arithmetic is the same
//! whatever N is. CSV outputs are rounded to 10 significant digits (see
//! [`spec::fmt_output`]), so the CSV does not depend on `--threads`.
//! Parts whose mesh, interfaces and settings a variant leaves alone come from the
//! superelement cache; changed parts are reduced (and cached) once.

pub mod apply;
pub mod outputs;
pub mod plots;
pub mod spec;

pub use spec::{Output, OutputKind, ParamValue, Parameter, Sampling, Study, Variant};

use crate::error::InputError;
use crate::system::model::SystemModel;
use crate::system::spec::SystemFile;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// How to run a study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Results folder.
    pub out_dir: PathBuf,
    /// Variants solved at the same time.
    pub threads: usize,
    /// Superelement cache.
    pub cache_dir: PathBuf,
    /// Show a progress bar (stderr).
    pub progress: bool,
    /// Draw the plots.
    pub plots: bool,
}

/// One finished variant.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantResult {
    /// Index in the design.
    pub index: usize,
    /// Parameter values.
    pub values: Vec<ParamValue>,
    /// Output values, study order (NaN: does not exist).
    pub outputs: Vec<f64>,
    /// Wall time of the variant (s); not part of the CSV.
    pub seconds: f64,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct StudySummary {
    /// Variants in the design.
    pub variants: usize,
    /// Variants computed in this run.
    pub computed: usize,
    /// Variants taken from an earlier run's results.jsonl.
    pub resumed: usize,
    /// Variants that failed (message per index).
    pub failed: Vec<(usize, String)>,
    /// Wall time of the run (s).
    pub seconds: f64,
    /// Mean wall time of a computed variant (s).
    pub seconds_per_variant: f64,
    /// All finished results, by index.
    pub results: Vec<VariantResult>,
    /// The CSV written.
    pub csv: PathBuf,
    /// Plots written.
    pub plots: Vec<PathBuf>,
}

/// The study's file names inside the results folder.
pub const JSONL: &str = "results.jsonl";
/// CSV of all finished variants, sorted by index.
pub const CSV: &str = "results.csv";

/// A study ready to run: design, parsed paths and the base system tree.
pub struct Prepared {
    /// The study.
    pub study: Study,
    /// The design.
    pub variants: Vec<Variant>,
    paths: Vec<(String, apply::FieldPath, bool)>,
    base: toml::Table,
}

/// Parse paths, read the system file and check every variant's edited file before any
/// computation, so a bad parameter fails in a second, naming itself.
pub fn prepare(study: Study) -> anyhow::Result<Prepared> {
    let mut paths = Vec::new();
    for (k, p) in study.parameters.iter().enumerate() {
        let fp = apply::parse_path(&p.path).map_err(|m| InputError::in_file(&study.file, format!("parameter {}: path '{}': {m}", k + 1, p.path)))?;
        paths.push((p.path.clone(), fp, p.scale));
    }
    let text = std::fs::read_to_string(&study.system).map_err(|e| InputError::in_file(&study.file, format!("system '{}': cannot read: {e}", study.system.display())))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(&study.system, e.message().to_string()))?;
    let variants = study.variants();
    // Each parameter alone at its first value: errors of the system schema (unknown field,
    // wrong type) are then the parameter's.
    if let Some(v0) = variants.first() {
        for (k, (p, fp, scale)) in paths.iter().enumerate() {
            let mut t = base.clone();
            apply::apply(&mut t, fp, &v0.values[k], *scale).map_err(|m| InputError::in_file(&study.file, format!("parameter {}: path '{p}': {m}", k + 1)))?;
            let s = toml::to_string(&t)?;
            toml::from_str::<SystemFile>(&s).map_err(|e| InputError::in_file(&study.file, format!("parameter {}: path '{p}': the edited system file is invalid: {}", k + 1, e.message().trim())))?;
        }
    }
    for v in &variants {
        apply::variant_text(&base, &paths, &v.values).map_err(|e| InputError::in_file(&study.file, format!("variant {}: {e}", v.index)))?;
    }
    Ok(Prepared { study, variants, paths, base })
}

impl Prepared {
    /// The system file text of a variant.
    pub fn text(&self, v: &Variant) -> anyhow::Result<String> {
        apply::variant_text(&self.base, &self.paths, &v.values)
    }

    /// Load and evaluate one variant (on the calling thread's rayon pool).
    pub fn evaluate(&self, v: &Variant, cache_dir: &Path) -> anyhow::Result<Vec<f64>> {
        let text = self.text(v)?;
        // The original path: relative recipes resolve, errors name the system file.
        let model = SystemModel::from_str(&text, &self.study.system, cache_dir, None, &|_| {})?;
        outputs::evaluate(&self.study, &model, cache_dir)
    }
}

fn jsonl_line(r: &VariantResult, study: &Study) -> String {
    let mut outs = serde_json::Map::new();
    for (o, v) in study.outputs.iter().zip(&r.outputs) {
        outs.insert(o.name.clone(), spec::num_json(*v));
    }
    let mut params = serde_json::Map::new();
    for (p, v) in study.parameters.iter().zip(&r.values) {
        params.insert(p.path.clone(), v.to_json());
    }
    serde_json::json!({"index": r.index, "parameters": params, "outputs": outs, "seconds": r.seconds}).to_string()
}

/// Finished variants of an earlier run whose parameter values still match the design; lines
/// that do not parse (an interrupted write) are ignored.
pub fn read_done(path: &Path, prep: &Prepared) -> anyhow::Result<BTreeMap<usize, VariantResult>> {
    let mut done = BTreeMap::new();
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(done) };
    for (ln, line) in text.lines().enumerate() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else { continue };
        let Some(index) = v["index"].as_u64().map(|i| i as usize) else { continue };
        let Some(var) = prep.variants.get(index) else {
            return Err(InputError::at_line(path, ln + 1, format!("variant {index} is not in the design ({} variants): results of another study? use another --out", prep.variants.len())).into());
        };
        let values: Option<Vec<ParamValue>> = prep.study.parameters.iter().map(|p| ParamValue::from_json(&v["parameters"][&p.path])).collect();
        if values.as_ref() != Some(&var.values) {
            return Err(InputError::at_line(path, ln + 1, format!("variant {index} was computed with other parameter values: results of another study? use another --out")).into());
        }
        let outs: Vec<f64> = prep.study.outputs.iter().map(|o| v["outputs"][&o.name].as_f64().unwrap_or(f64::NAN)).collect();
        if prep.study.outputs.iter().any(|o| v["outputs"].get(&o.name).is_none()) {
            continue;
        }
        done.insert(index, VariantResult { index, values: var.values.clone(), outputs: outs, seconds: v["seconds"].as_f64().unwrap_or(0.0) });
    }
    Ok(done)
}

/// The CSV text: index, parameters, outputs (shortest round-trip numbers; empty = none).
pub fn csv_text(study: &Study, results: &[VariantResult]) -> String {
    let mut s = String::from("index");
    for p in &study.parameters {
        s += &format!(",{}", if p.scale { format!("{} (scale)", p.path) } else { p.path.clone() });
    }
    for o in &study.outputs {
        s += &format!(",{} [{}]", o.name, o.kind.unit());
    }
    s.push('\n');
    for r in results {
        s += &r.index.to_string();
        for v in &r.values {
            s += &format!(",{}", v.csv());
        }
        for x in &r.outputs {
            s += &format!(",{}", spec::fmt_output(*x));
        }
        s.push('\n');
    }
    s
}

/// Run (or resume) a prepared study.
pub fn run(prep: &Prepared, opts: &StudyOptions) -> anyhow::Result<StudySummary> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(&opts.out_dir).map_err(|e| InputError::Entity(format!("--out {}: cannot create: {e}", opts.out_dir.display())))?;
    let jsonl = opts.out_dir.join(JSONL);
    let done = read_done(&jsonl, prep)?;
    let resumed = done.len();
    let todo: Vec<&Variant> = prep.variants.iter().filter(|v| !done.contains_key(&v.index)).collect();
    // Append after a partial last line without gluing onto it.
    let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&jsonl).map_err(|e| anyhow::anyhow!("{}: {e}", jsonl.display()))?;
    if let Ok(b) = std::fs::read(&jsonl) {
        if b.last().is_some_and(|&c| c != b'\n') {
            file.write_all(b"\n")?;
        }
    }
    let file = Mutex::new(file);
    let pb = if opts.progress { indicatif::ProgressBar::new(todo.len() as u64) } else { indicatif::ProgressBar::hidden() };
    pb.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} variants [{elapsed_precise} < {eta_precise}] {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if resumed > 0 {
        pb.println(format!("resuming: {resumed} of {} variants already in {}", prep.variants.len(), jsonl.display()));
    }
    let one_variant = |v: &Variant, one: &rayon::ThreadPool| -> Result<VariantResult, (usize, anyhow::Error)> {
                let tv = std::time::Instant::now();
                let outs = one.install(|| prep.evaluate(v, &opts.cache_dir)).map_err(|e| (v.index, e))?;
                let r = VariantResult { index: v.index, values: v.values.clone(), outputs: outs, seconds: tv.elapsed().as_secs_f64() };
                let line = jsonl_line(&r, &prep.study) + "\n";
                if let Ok(mut f) = file.lock() {
                    // One write per line; a crash leaves at most a partial last line.
                    f.write_all(line.as_bytes()).and_then(|_| f.flush()).map_err(|e| (v.index, anyhow::anyhow!("{}: {e}", jsonl.display())))?;
                }
                pb.inc(1);
                pb.set_message(format!("variant {} in {:.1} s", v.index, r.seconds));
                Ok(r)
    };
    // The first variant alone: it fills the superelement cache (parameters never change a
    // part's reduction), so parallel variants only read it and never reduce the same part
    // twice at once.
    let mut fresh: Vec<Result<VariantResult, (usize, anyhow::Error)>> = Vec::new();
    if let Some(first) = todo.first() {
        pb.set_message("first variant (fills the superelement cache)");
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        match one_variant(first, &one) {
            Ok(r) => fresh.push(Ok(r)),
            // A bad output or model error would fail every variant: stop at once, with
            // the error as it is (an input error keeps its exit code).
            Err((i, e)) => {
                pb.finish_and_clear();
                return Err(e.context(format!("study {}: variant {i}", prep.study.file.display())));
            }
        }
    }
    // N plain worker threads, each with its own one-thread rayon pool, pull variants from a
    // shared counter: exactly N variants at a time (nested rayon pools would let a waiting
    // worker start further variants), and each variant's arithmetic is the same for any N.
    let next = std::sync::atomic::AtomicUsize::new(1);
    let rest = Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for _ in 0..opts.threads.max(1).min(todo.len().max(1)) {
            sc.spawn(|| {
                let one = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(p) => p,
                    Err(e) => {
                        if let Ok(mut r) = rest.lock() {
                            r.push(Err((usize::MAX, anyhow::Error::from(e))));
                        }
                        return;
                    }
                };
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(v) = todo.get(i) else { break };
                    let r = one_variant(v, &one);
                    if let Ok(mut out) = rest.lock() {
                        out.push(r);
                    }
                }
            });
        }
    });
    fresh.extend(rest.into_inner().unwrap_or_default());
    pb.finish_and_clear();
    let mut all = done;
    let mut failed = Vec::new();
    let mut secs = Vec::new();
    for r in fresh {
        match r {
            Ok(r) => {
                secs.push(r.seconds);
                all.insert(r.index, r);
            }
            Err((i, e)) => failed.push((i, format!("{e:#}"))),
        }
    }
    failed.sort();
    let results: Vec<VariantResult> = all.into_values().collect();
    let csv = opts.out_dir.join(CSV);
    crate::atomic_write::write_atomic(&csv, csv_text(&prep.study, &results).as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", csv.display()))?;
    let mut plots = Vec::new();
    if opts.plots && !results.is_empty() {
        let range = prep.base.get("operating").and_then(|o| o.get("speed_range_rpm")).and_then(|r| r.as_array()).and_then(|a| {
            let v: Vec<f64> = a.iter().filter_map(|x| x.as_float().or(x.as_integer().map(|i| i as f64))).collect();
            (v.len() == 2).then(|| [v[0], v[1]])
        });
        plots = plots::plot_study(&prep.study, &results, range, &opts.out_dir)?;
    }
    let computed = secs.len();
    Ok(StudySummary {
        variants: prep.variants.len(),
        computed,
        resumed,
        failed,
        seconds: t0.elapsed().as_secs_f64(),
        seconds_per_variant: if computed > 0 { secs.iter().sum::<f64>() / computed as f64 } else { 0.0 },
        results,
        csv,
        plots,
    })
}

/// `rotorcms study STUDY.toml [--out DIR] [--threads N]`.
pub fn study_command(path: &Path, out: Option<&Path>, threads: Option<usize>, cache_dir: &Path) -> anyhow::Result<StudySummary> {
    let study = Study::load(path)?;
    let out_dir = out.map(Path::to_path_buf).unwrap_or_else(|| {
        let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "study".into());
        PathBuf::from("plots").join(format!("study_{stem}"))
    });
    if threads == Some(0) {
        return Err(InputError::Entity("--threads must be >= 1".into()).into());
    }
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let prep = prepare(study)?;
    println!("study {}: {} variants of {} ({} parameters, {} outputs), {threads} threads", path.display(), prep.variants.len(), prep.study.system.display(), prep.study.parameters.len(), prep.study.outputs.len());
    let opts = StudyOptions { out_dir, threads, cache_dir: cache_dir.to_path_buf(), progress: true, plots: true };
    let s = run(&prep, &opts)?;
    print!("{}", format_table(&prep.study, &s.results));
    println!(
        "{} computed ({:.2} s per variant), {} resumed, {} failed, {:.1} s wall",
        s.computed, s.seconds_per_variant, s.resumed, s.failed.len(), s.seconds
    );
    println!("wrote {}", s.csv.display());
    for p in &s.plots {
        println!("wrote {}", p.display());
    }
    if let Some((i, m)) = s.failed.first() {
        return Err(anyhow::anyhow!("{} of {} variants failed; first: variant {i}: {m}", s.failed.len(), s.variants));
    }
    Ok(s)
}

/// Text table of the results.
pub fn format_table(study: &Study, results: &[VariantResult]) -> String {
    let mut s = String::from("  index");
    for (k, _) in study.parameters.iter().enumerate() {
        s += &format!("  {:>12}", format!("p{}", k + 1));
    }
    for o in &study.outputs {
        s += &format!("  {:>16}", format!("{} [{}]", o.name, o.kind.unit()));
    }
    s.push('\n');
    for r in results {
        s += &format!("  {:>5}", r.index);
        for v in &r.values {
            let c = v.csv();
            s += &format!("  {:>12}", if c.len() > 12 { format!("{:.4e}", v.axis_value()) } else { c });
        }
        for x in &r.outputs {
            let a = x.abs();
            let t = if !x.is_finite() { "-".into() } else if (0.1..1e6).contains(&a) { format!("{x:.2}") } else { format!("{x:.5e}") };
            s += &format!("  {:>16}", t);
        }
        s.push('\n');
    }
    for (k, p) in study.parameters.iter().enumerate() {
        s += &format!("  p{} = {}{}\n", k + 1, p.path, if p.scale { " (scale factor)" } else { "" });
    }
    s
}
