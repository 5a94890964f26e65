//! Parameter studies on a system file: a design of experiments (value lists, full factorial
//! or Latin hypercube), each variant's system file edited as a TOML tree, solved in parallel
//! over variants, with resumable results (`results.jsonl`), a CSV and plots.
//!
//! N worker threads each own a one-thread rayon pool and take variants from a shared
//! counter, so exactly N variants run at a time and each variant's arithmetic is the same
//! whatever N is (and the same in a Slurm shard: [`cluster`]). The CSV is always written from
//! the results read back from `results.jsonl`, so a local run and merged shards go through
//! the same text; outputs are rounded to 10 significant digits there (see
//! [`spec::fmt_output`]) as a guard for clusters of different CPUs, whose SIMD kernels may
//! differ in the last bits. Parts whose mesh, interfaces and settings a variant leaves alone
//! come from the superelement cache; changed parts (mesh parameters) are reduced once, before
//! the parallel phase ([`warm_cache`]).

pub mod apply;
pub mod cluster;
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
    /// Run only this shard of the design.
    pub shard: Option<cluster::Shard>,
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
    /// Its parts: load, assembly, modes at rest, linear analyses, transient run-up (s); not
    /// part of the CSV.
    pub timing: [f64; 5],
    /// The same stages in CPU time of the variant's thread (s; NaN where not measured).
    pub cpu: [f64; 5],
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
    /// Mean of its parts over the computed variants: load, assembly, modes, linear analyses,
    /// transient run-up (s).
    pub timing_per_variant: [f64; 5],
    /// The same in CPU time of the variants' threads (s).
    pub cpu_per_variant: [f64; 5],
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
    /// Per path after the parameters: (parameter, link index).
    links: Vec<(usize, usize)>,
    base: toml::Table,
    meshes: Vec<apply::MeshBase>,
}

/// Folder (in the cache) of the part definitions edited by mesh parameters.
pub fn parts_dir(cache_dir: &Path) -> PathBuf {
    cache_dir.join("study_parts")
}

/// Fail unless `cache_dir` exists or can be created and a file can be written in it; called
/// before anything else is written, so a bad cache leaves nothing behind.
pub fn check_cache_writable(cache_dir: &Path) -> anyhow::Result<()> {
    let bad = |e: std::io::Error| InputError::Entity(format!("cache directory '{}' is not writable: {e} (give another --cache)", cache_dir.display()));
    std::fs::create_dir_all(cache_dir).map_err(bad)?;
    let probe = cache_dir.join(format!(".write_test_{}", std::process::id()));
    std::fs::write(&probe, b"x").map_err(bad)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Parse paths, read the system file and check every variant's edited file before any
/// computation, so a bad parameter fails in a second, naming itself.
pub fn prepare(study: Study) -> anyhow::Result<Prepared> {
    let mut paths = Vec::new();
    for (k, p) in study.parameters.iter().enumerate() {
        let fp = apply::parse_path(&p.path).map_err(|m| InputError::in_file(&study.file, format!("parameter {}: path '{}': {m}", k + 1, p.path)))?;
        paths.push((p.path.clone(), fp, p.scale));
    }
    // Linked fields after the parameters; their values follow the parameter's level.
    let mut links = Vec::new();
    for (k, p) in study.parameters.iter().enumerate() {
        for (li, l) in p.links.iter().enumerate() {
            let fp = apply::parse_path(&l.path).map_err(|m| InputError::in_file(&study.file, format!("parameter {} link {}: path '{}': {m}", k + 1, li + 1, l.path)))?;
            paths.push((l.path.clone(), fp, l.scale));
            links.push((k, li));
        }
    }
    let text = std::fs::read_to_string(&study.system).map_err(|e| InputError::in_file(&study.file, format!("system '{}': cannot read: {e}", study.system.display())))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(&study.system, e.message().to_string()))?;
    let variants = study.variants();
    if variants.is_empty() {
        return Err(InputError::in_file(&study.file, "the design has no variants").into());
    }
    let system_dir = study.system.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut meshes: Vec<apply::MeshBase> = Vec::new();
    for (k, (p, fp, _)) in paths.iter().enumerate() {
        let name = fp.entry.clone().unwrap_or_default();
        if fp.is_mesh && !meshes.iter().any(|m| m.part == name) {
            meshes.push(apply::read_mesh_base(&base, &system_dir, &name).map_err(|m| InputError::in_file(&study.file, format!("parameter {}: path '{p}': {m}", k + 1)))?);
        }
    }
    // Each parameter alone at its first value: errors of the system schema (unknown field,
    // wrong type) are then the parameter's.
    if let Some(v0) = variants.first() {
        let v0 = expand(&study, &links, &v0.values);
        for (k, (p, fp, scale)) in paths.iter().enumerate() {
            let who = |m: String| InputError::in_file(&study.file, format!("parameter {}: path '{p}': {m}", k + 1));
            if fp.is_mesh {
                let m = meshes.iter().find(|m| Some(&m.part) == fp.entry.as_ref()).ok_or_else(|| who("no such part".into()))?;
                let mut d = m.def.clone();
                apply::apply_mesh(&mut d, fp, &v0[k], *scale).map_err(who)?;
                let text = toml::to_string(&d)?;
                crate::mesh::generators::parse_part_toml(&text, &m.recipe_path).map_err(|e| who(format!("the edited part definition is invalid: {e}")))?;
                continue;
            }
            let mut t = base.clone();
            apply::apply(&mut t, fp, &v0[k], *scale).map_err(who)?;
            let s = toml::to_string(&t)?;
            toml::from_str::<SystemFile>(&s).map_err(|e| who(format!("the edited system file is invalid: {}", e.message().trim())))?;
        }
    }
    for v in &variants {
        apply::variant_text(&base, &paths, &expand(&study, &links, &v.values), &meshes, None).map_err(|e| InputError::in_file(&study.file, format!("variant {}: {e}", v.index)))?;
    }
    Ok(Prepared { study, variants, paths, links, base, meshes })
}

/// A variant's values followed by its linked values (the link's value at the parameter's level).
fn expand(study: &Study, links: &[(usize, usize)], values: &[ParamValue]) -> Vec<ParamValue> {
    let mut out = values.to_vec();
    for &(k, li) in links {
        let p = &study.parameters[k];
        let level = p.values.iter().position(|x| Some(x) == values.get(k)).unwrap_or(0);
        out.push(p.links[li].values[level].clone());
    }
    out
}

impl Prepared {
    /// The system file text of a variant; mesh parameters write their edited part
    /// definitions under the cache (see [`parts_dir`]).
    pub fn text(&self, v: &Variant, cache_dir: &Path) -> anyhow::Result<String> {
        apply::variant_text(&self.base, &self.paths, &expand(&self.study, &self.links, &v.values), &self.meshes, Some(&parts_dir(cache_dir)))
    }

    /// Does the study vary a part's mesh (so some variants need their own reductions)?
    pub fn has_mesh_parameters(&self) -> bool {
        self.paths.iter().any(|p| p.1.is_mesh)
    }

    /// The model of one variant.
    pub fn load(&self, v: &Variant, cache_dir: &Path) -> anyhow::Result<SystemModel> {
        let text = self.text(v, cache_dir)?;
        // The original path: relative recipes resolve, errors name the system file.
        SystemModel::from_str(&text, &self.study.system, cache_dir, None, &|_| {})
    }

    /// Load and evaluate one variant (on the calling thread's rayon pool).
    pub fn evaluate(&self, v: &Variant, cache_dir: &Path) -> anyhow::Result<Vec<f64>> {
        Ok(self.evaluate_full(v, cache_dir)?.outputs)
    }

    /// [`Prepared::evaluate`] with the Campbell diagram and the timing.
    pub fn evaluate_full(&self, v: &Variant, cache_dir: &Path) -> anyhow::Result<outputs::Evaluated> {
        let t0 = std::time::Instant::now();
        let c0 = outputs::thread_cpu_seconds();
        let model = self.load(v, cache_dir)?;
        let t_load = t0.elapsed().as_secs_f64();
        let c_load = outputs::thread_cpu_seconds() - c0;
        let mut e = outputs::evaluate(&self.study, model, cache_dir)?;
        e.seconds[0] = t_load;
        e.cpu_seconds[0] = c_load;
        Ok(e)
    }

    /// The variants (one per distinct geometry) whose loading builds every superelement the
    /// design needs: the first variant, and the first of every other combination of mesh
    /// parameter values.
    pub fn cache_variants(&self) -> Vec<&Variant> {
        let mesh_k: Vec<usize> = (0..self.paths.len()).filter(|&k| self.paths[k].1.is_mesh).collect();
        let mut seen: Vec<Vec<ParamValue>> = Vec::new();
        let mut out = Vec::new();
        for v in &self.variants {
            let all = expand(&self.study, &self.links, &v.values);
            let key: Vec<ParamValue> = mesh_k.iter().map(|&k| all[k].clone()).collect();
            if !seen.contains(&key) {
                seen.push(key);
                out.push(v);
            }
        }
        out
    }
}

/// Build (or check) every superelement the design needs, one geometry after the other, so
/// that parallel variants (and Slurm shards) only ever read the cache. Returns the number of
/// models loaded.
pub fn warm_cache(prep: &Prepared, cache_dir: &Path, progress: &dyn Fn(&str)) -> anyhow::Result<usize> {
    let vs = prep.cache_variants();
    let one = rayon::ThreadPoolBuilder::new().num_threads(std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).build()?;
    for (i, v) in vs.iter().enumerate() {
        progress(&format!("superelement cache: geometry {}/{} (variant {})", i + 1, vs.len(), v.index));
        one.install(|| prep.load(v, cache_dir)).map_err(|e| e.context(format!("study {}: variant {}", prep.study.file.display(), v.index)))?;
    }
    Ok(vs.len())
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
    // serde_json (without its float_roundtrip feature) may read a number back 1 ulp off, so
    // the outputs are also stored as their exact bits; a resumed or merged CSV then matches.
    let bits: Vec<String> = r.outputs.iter().map(|x| format!("{:016x}", x.to_bits())).collect();
    serde_json::json!({"index": r.index, "parameters": params, "outputs": outs, "output_bits": bits, "seconds": r.seconds, "timing_s": {"load": r.timing[0], "assembly": r.timing[1], "modes": r.timing[2], "analyses": r.timing[3], "runup_transient": r.timing[4]}, "cpu_s": {"load": spec::num_json(r.cpu[0]), "assembly": spec::num_json(r.cpu[1]), "modes": spec::num_json(r.cpu[2]), "analyses": spec::num_json(r.cpu[3]), "runup_transient": spec::num_json(r.cpu[4])}}).to_string()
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
        if !values.as_ref().is_some_and(|vals| same_values(vals, &var.values)) {
            return Err(InputError::at_line(path, ln + 1, format!("variant {index} was computed with other parameter values: results of another study? use another --out")).into());
        }
        let mut outs: Vec<f64> = prep.study.outputs.iter().map(|o| v["outputs"][&o.name].as_f64().unwrap_or(f64::NAN)).collect();
        if let Some(b) = v["output_bits"].as_array().filter(|b| b.len() == outs.len()) {
            let exact: Option<Vec<f64>> = b.iter().map(|x| x.as_str().and_then(|h| u64::from_str_radix(h, 16).ok()).map(f64::from_bits)).collect();
            // Only when they are the same numbers (a hand-edited line keeps its text).
            if let Some(ex) = exact.filter(|ex| ex.iter().zip(&outs).all(|(a, b)| close(*a, *b))) {
                outs = ex;
            }
        }
        if prep.study.outputs.iter().any(|o| v["outputs"].get(&o.name).is_none()) {
            continue;
        }
        let tm = |k: &str| v["timing_s"][k].as_f64().unwrap_or(f64::NAN);
        done.insert(index, VariantResult { index, values: var.values.clone(), outputs: outs, seconds: v["seconds"].as_f64().unwrap_or(0.0), timing: [tm("load"), tm("assembly"), tm("modes"), tm("analyses"), v["timing_s"].get("runup_transient").and_then(|x| x.as_f64()).unwrap_or(0.0)], cpu: ["load", "assembly", "modes", "analyses", "runup_transient"].map(|k| v["cpu_s"][k].as_f64().unwrap_or(f64::NAN)) });
    }
    Ok(done)
}

/// Equal to within 4 ulp (JSON text read back without exact rounding), or both NaN.
fn close(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b || (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs())
}

fn same_values(a: &[ParamValue], b: &[ParamValue]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| match (x, y) {
            (ParamValue::Num(p), ParamValue::Num(q)) => close(*p, *q),
            (ParamValue::Array(p), ParamValue::Array(q)) => p.len() == q.len() && p.iter().zip(q).all(|(u, v)| close(*u, *v)),
            _ => false,
        })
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

/// Run (or resume) a prepared study, or one shard of it.
pub fn run(prep: &Prepared, opts: &StudyOptions) -> anyhow::Result<StudySummary> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(&opts.out_dir).map_err(|e| InputError::Entity(format!("--out {}: cannot create: {e}", opts.out_dir.display())))?;
    let jsonl = opts.out_dir.join(JSONL);
    let done = read_done(&jsonl, prep)?;
    let range = match opts.shard {
        Some(sh) => sh.range(prep.variants.len()),
        None => 0..prep.variants.len(),
    };
    let resumed = done.keys().filter(|i| range.contains(i)).count();
    let todo: Vec<&Variant> = prep.variants[range.clone()].iter().filter(|v| !done.contains_key(&v.index)).collect();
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
        pb.println(format!("resuming: {resumed} of {} variants already in {}", range.len(), jsonl.display()));
    }
    let one_variant = |v: &Variant, one: &rayon::ThreadPool| -> Result<VariantResult, (usize, anyhow::Error)> {
        let tv = std::time::Instant::now();
        let ev = one.install(|| prep.evaluate_full(v, &opts.cache_dir)).map_err(|e| (v.index, e))?;
        let r = VariantResult { index: v.index, values: v.values.clone(), outputs: ev.outputs, seconds: tv.elapsed().as_secs_f64(), timing: ev.seconds, cpu: ev.cpu_seconds };
        let line = jsonl_line(&r, &prep.study) + "\n";
        if let Ok(mut f) = file.lock() {
            // One write per line; a crash leaves at most a partial last line.
            f.write_all(line.as_bytes()).and_then(|_| f.flush()).map_err(|e| (v.index, anyhow::anyhow!("{}: {e}", jsonl.display())))?;
        }
        pb.inc(1);
        pb.set_message(format!("variant {} in {:.1} s", v.index, r.seconds));
        Ok(r)
    };
    // Every superelement first, one geometry at a time: parallel variants then only read the
    // cache and never reduce the same part twice at once.
    if !todo.is_empty() {
        pb.set_message("filling the superelement cache");
        if let Err(e) = warm_cache(prep, &opts.cache_dir, &|m| pb.set_message(m.to_string())) {
            pb.finish_and_clear();
            return Err(e);
        }
    }
    // N plain worker threads, each with its own one-thread rayon pool, pull variants from a
    // shared counter: exactly N variants at a time (nested rayon pools would let a waiting
    // worker start further variants), and each variant's arithmetic is the same for any N.
    let next = std::sync::atomic::AtomicUsize::new(0);
    let fresh_m = Mutex::new(Vec::new());
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|sc| {
        for _ in 0..opts.threads.max(1).min(todo.len().max(1)) {
            sc.spawn(|| {
                let one = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(p) => p,
                    Err(e) => {
                        if let Ok(mut r) = fresh_m.lock() {
                            r.push(Err((usize::MAX, anyhow::Error::from(e))));
                        }
                        return;
                    }
                };
                loop {
                    if stop.load(std::sync::atomic::Ordering::SeqCst) {
                        break;
                    }
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(v) = todo.get(i) else { break };
                    let r = one_variant(v, &one);
                    // An input error (bad output name, ...) would fail every variant: stop.
                    if let Err((_, e)) = &r {
                        if e.downcast_ref::<InputError>().is_some() {
                            stop.store(true, std::sync::atomic::Ordering::SeqCst);
                        }
                    }
                    if let Ok(mut out) = fresh_m.lock() {
                        out.push(r);
                    }
                }
            });
        }
    });
    let fresh = fresh_m.into_inner().unwrap_or_default();
    pb.finish_and_clear();
    let mut failed = Vec::new();
    let mut secs = Vec::new();
    let mut tsum = [0.0; 5];
    let mut csum = [0.0; 5];
    let mut input_error = None;
    for r in fresh {
        match r {
            Ok(r) => {
                secs.push(r.seconds);
                for (a, b) in tsum.iter_mut().zip(r.timing) {
                    *a += b;
                }
                for (a, b) in csum.iter_mut().zip(r.cpu) {
                    *a += b;
                }
            }
            Err((i, e)) => {
                if input_error.is_none() && e.downcast_ref::<InputError>().is_some() {
                    input_error = Some(e.context(format!("study {}: variant {i}", prep.study.file.display())));
                    continue;
                }
                failed.push((i, format!("{e:#}")));
            }
        }
    }
    if let Some(e) = input_error {
        return Err(e);
    }
    failed.sort();
    // The results as read back from the JSONL: the same text path as a merge of shards.
    let all = read_done(&jsonl, prep)?;
    let results: Vec<VariantResult> = all.into_values().filter(|r| range.contains(&r.index)).collect();
    let csv = opts.out_dir.join(CSV);
    crate::atomic_write::write_atomic(&csv, csv_text(&prep.study, &results).as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", csv.display()))?;
    let plots = if opts.plots && !results.is_empty() { draw_plots(prep, &results, &opts.out_dir, &opts.cache_dir)? } else { Vec::new() };
    let computed = secs.len();
    Ok(StudySummary {
        variants: range.len(),
        computed,
        resumed,
        failed,
        seconds: t0.elapsed().as_secs_f64(),
        seconds_per_variant: if computed > 0 { secs.iter().sum::<f64>() / computed as f64 } else { 0.0 },
        timing_per_variant: tsum.map(|t| if computed > 0 { t / computed as f64 } else { 0.0 }),
        cpu_per_variant: csum.map(|t| if computed > 0 { t / computed as f64 } else { 0.0 }),
        results,
        csv,
        plots,
    })
}

/// The operating speed range of the base system file.
pub fn speed_range(prep: &Prepared) -> Option<[f64; 2]> {
    prep.base.get("operating").and_then(|o| o.get("speed_range_rpm")).and_then(|r| r.as_array()).and_then(|a| {
        let v: Vec<f64> = a.iter().filter_map(|x| x.as_float().or(x.as_integer().map(|i| i as f64))).collect();
        (v.len() == 2).then(|| [v[0], v[1]])
    })
}

/// All study plots: main effects, scatters, tornado, and (with a Campbell analysis) the
/// overlaid Campbell diagrams of the chosen variants (recomputed: the results keep numbers
/// only).
pub fn draw_plots(prep: &Prepared, results: &[VariantResult], dir: &Path, cache_dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let range = speed_range(prep);
    let mut plots = plots::plot_study(&prep.study, results, range, dir)?;
    let t = dir.join("tornado.png");
    plots::plot_tornado(&prep.study, results, &t)?;
    plots.push(t);
    if prep.study.analyses.iter().any(|a| a == "campbell") {
        let chosen: Vec<usize> = match &prep.study.campbell_variants {
            Some(c) => c.clone(),
            None => {
                let mut c = vec![0, prep.variants.len() - 1];
                c.dedup();
                c
            }
        };
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        let mut curves = Vec::new();
        for &i in &chosen {
            let Some(v) = prep.variants.get(i) else { continue };
            let e = one.install(|| prep.evaluate_full(v, cache_dir))?;
            if let Some(c) = e.campbell {
                curves.push((variant_label(prep, v), c));
            }
        }
        if !curves.is_empty() {
            let p = dir.join("campbell_variants.png");
            plots::plot_campbell_overlay(&curves, &format!("Campbell diagrams of {} variants (forward whirl)", curves.len()), &p)?;
            plots.push(p);
        }
    }
    Ok(plots)
}

/// "#3: preload=2500, ..." with short parameter names (last path segment); an array
/// parameter shows its first entry that varies over the design.
pub fn variant_label(prep: &Prepared, v: &Variant) -> String {
    let parts: Vec<String> = prep
        .study
        .parameters
        .iter()
        .enumerate()
        .zip(&v.values)
        .map(|((k, p), x)| {
            let short = p.path.rsplit('.').next().unwrap_or(&p.path);
            let (name, val) = match x {
                ParamValue::Array(a) => {
                    let first = prep.variants.first().map(|f| &f.values[k]);
                    let j = (0..a.len()).find(|&j| prep.variants.iter().any(|w| matches!(&w.values[k], ParamValue::Array(b) if b.get(j) != a.get(j)) || (matches!(first, Some(ParamValue::Array(b)) if b.get(j) != a.get(j))))).unwrap_or(0);
                    (format!("{short}[{j}]"), a.get(j).copied().unwrap_or(f64::NAN))
                }
                ParamValue::Num(n) => (short.to_string(), *n),
            };
            let t = if val != 0.0 && (val.abs() < 1e-2 || val.abs() >= 1e5) { format!("{val:.3e}") } else { format!("{}", (val * 1e4).round() / 1e4) };
            format!("{name}{}={t}", if p.scale { "(x)" } else { "" })
        })
        .collect();
    format!("#{}: {}", v.index, parts.join(", "))
}

/// Everything `rotorcms study` takes.
#[derive(Debug, Clone, Default)]
pub struct StudyArgs {
    /// Study file (not needed with `merge`, whose manifest names it).
    pub study: Option<PathBuf>,
    /// Results folder (default `plots/study_<name>`).
    pub out: Option<PathBuf>,
    /// Variants at once (default: all cores).
    pub threads: Option<usize>,
    /// Superelement cache.
    pub cache: PathBuf,
    /// `I/N`: run one shard.
    pub shard: Option<String>,
    /// Write the Slurm scripts.
    pub slurm: bool,
    /// Also submit them (`sbatch`).
    pub submit: bool,
    /// Slurm settings.
    pub slurm_options: cluster::SlurmOptions,
    /// Merge the shards of this results folder.
    pub merge: Option<PathBuf>,
    /// Only build the superelements of the design.
    pub warm_cache: bool,
}

fn default_out(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "study".into());
    PathBuf::from("plots").join(format!("study_{stem}"))
}

/// `rotorcms study ...`: a local run, one shard, the Slurm scripts, the merge or the cache
/// job. Every input is checked before anything is written.
pub fn study_main(a: &StudyArgs) -> anyhow::Result<()> {
    if a.threads == Some(0) {
        return Err(InputError::Entity("--threads must be >= 1".into()).into());
    }
    let modes = [a.shard.is_some(), a.slurm, a.merge.is_some(), a.warm_cache].iter().filter(|&&x| x).count();
    if modes > 1 {
        return Err(InputError::Entity("give at most one of --shard, --slurm, --merge, --warm-cache".into()).into());
    }
    if a.submit && !a.slurm {
        return Err(InputError::Entity("--submit belongs to --slurm".into()).into());
    }
    let shard = a.shard.as_deref().map(cluster::Shard::parse).transpose()?;
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    if let Some(dir) = &a.merge {
        let (study_path, cache_m) = match &a.study {
            Some(s) => (s.clone(), a.cache.clone()),
            None => cluster::read_manifest(dir)?,
        };
        let cache = if a.study.is_none() && a.cache == Path::new("reductions/cache") { cache_m } else { a.cache.clone() };
        let prep = prepare(Study::load(&study_path)?)?;
        let m = cluster::merge(&prep, dir, &cache, true)?;
        print!("{}", format_table(&prep.study, &m.results));
        println!("merged {} variants from {} shard file(s)", m.results.len(), m.files.len());
        println!("wrote {}", dir.join(JSONL).display());
        println!("wrote {}", m.csv.display());
        for p in &m.plots {
            println!("wrote {}", p.display());
        }
        return Ok(());
    }
    let path = a.study.as_deref().ok_or_else(|| InputError::Entity("rotorcms study: give a STUDY.toml (or --merge DIR)".into()))?;
    let study = Study::load(path)?;
    let out_dir = a.out.clone().unwrap_or_else(|| default_out(path));
    let prep = prepare(study)?;
    check_cache_writable(&a.cache)?;
    if a.warm_cache {
        let n = warm_cache(&prep, &a.cache, &|m| eprintln!("{m}"))?;
        println!("superelement cache {}: {n} geometr{} of {} variants ready", a.cache.display(), if n == 1 { "y" } else { "ies" }, prep.variants.len());
        return Ok(());
    }
    if a.slurm {
        let mut so = a.slurm_options.clone();
        so.cpus_per_task = a.threads.unwrap_or(so.cpus_per_task.max(1));
        let s = cluster::write_slurm(&prep, path, &out_dir, &a.cache, &so)?;
        for f in &s.files {
            println!("wrote {}", f.display());
        }
        let submit = s.files.last().cloned().unwrap_or_default();
        if a.submit {
            let st = std::process::Command::new("bash").arg(&submit).status().map_err(|e| anyhow::anyhow!("cannot run {}: {e}", submit.display()))?;
            anyhow::ensure!(st.success(), "{} failed ({st})", submit.display());
        } else {
            println!("submit with: bash {}", submit.display());
        }
        println!("then: rotorcms study --merge {} (the merge job does it)", out_dir.display());
        return Ok(());
    }
    let opts = match shard {
        Some(sh) => {
            cluster::write_manifest(&out_dir, path, prep.variants.len(), Some(sh.count), &a.cache)?;
            cluster::shard_options(&out_dir, sh, threads, &a.cache)
        }
        None => StudyOptions { out_dir: out_dir.clone(), threads, cache_dir: a.cache.clone(), progress: true, plots: true, shard: None },
    };
    let what = match shard {
        Some(sh) => format!("shard {}/{} (variants {:?})", sh.index, sh.count, sh.range(prep.variants.len())),
        None => format!("{} variants", prep.variants.len()),
    };
    println!("study {}: {what} of {} ({} parameters, {} outputs), {threads} threads", path.display(), prep.study.system.display(), prep.study.parameters.len(), prep.study.outputs.len());
    let s = run(&prep, &opts)?;
    print!("{}", format_table(&prep.study, &s.results));
    println!("{} computed ({:.2} s per variant), {} resumed, {} failed, {:.1} s wall", s.computed, s.seconds_per_variant, s.resumed, s.failed.len(), s.seconds);
    if s.computed > 0 {
        let [l, a, m, x, tr] = s.timing_per_variant;
        println!("per variant: load {l:.2} s, assembly {a:.2} s, modes at rest {m:.2} s, analyses {x:.2} s (linear: {:.2} s), transient run-up {tr:.2} s", a + m + x);
        let [l, a, m, x, tr] = s.cpu_per_variant;
        println!("per variant, CPU time of its thread: load {l:.2} s, assembly {a:.2} s, modes at rest {m:.2} s, analyses {x:.2} s (linear: {:.2} s), transient run-up {tr:.2} s", a + m + x);
    }
    println!("wrote {}", s.csv.display());
    for p in &s.plots {
        println!("wrote {}", p.display());
    }
    if let Some((i, m)) = s.failed.first() {
        return Err(anyhow::anyhow!("{} of {} variants failed; first: variant {i}: {m}", s.failed.len(), s.variants));
    }
    Ok(())
}

/// `rotorcms study STUDY.toml [--out DIR] [--threads N]` as a library call.
pub fn study_command(path: &Path, out: Option<&Path>, threads: Option<usize>, cache_dir: &Path) -> anyhow::Result<StudySummary> {
    let study = Study::load(path)?;
    let out_dir = out.map(Path::to_path_buf).unwrap_or_else(|| default_out(path));
    if threads == Some(0) {
        return Err(InputError::Entity("--threads must be >= 1".into()).into());
    }
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let prep = prepare(study)?;
    check_cache_writable(cache_dir)?;
    run(&prep, &StudyOptions { out_dir, threads, cache_dir: cache_dir.to_path_buf(), progress: false, plots: true, shard: None })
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
