//! Studies on a cluster: shards of the design (`--shard I/N`), Slurm job scripts
//! (`--slurm`) and the merge of the shards' results (`--merge DIR`).
//!
//! Layout of a results folder DIR:
//! * `DIR/study.json` — the manifest: the study file (absolute), the number of variants and
//!   shards, the cache; `--merge DIR` needs nothing else.
//! * `DIR/shards/I_of_N/results.jsonl` — one shard's results (resumable like a local run).
//! * `DIR/slurm/{cache,array,merge}.sbatch`, `DIR/slurm/submit.sh`, `DIR/slurm/logs/`.
//! * `DIR/results.jsonl`, `DIR/results.csv`, plots — written by the merge, the same files a
//!   local run writes (the CSV is byte-identical to a local run's on the same machine).
//!
//! Variant assignment is deterministic: shard I of N holds the contiguous index block
//! `[floor((I-1) V / N), floor(I V / N))` of the V variants.

use super::{JSONL, Prepared, StudyOptions, VariantResult, csv_text, read_done};
use crate::error::InputError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One shard of a design: `index` of `count`, 1-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based shard number.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parse `I/N` (1 <= I <= N).
    pub fn parse(s: &str) -> Result<Shard, InputError> {
        let bad = |why: &str| InputError::Entity(format!("--shard '{s}': {why} (expected I/N with 1 <= I <= N, e.g. 2/8)"));
        let (a, b) = s.split_once('/').ok_or_else(|| bad("no '/'"))?;
        let index: usize = a.trim().parse().map_err(|_| bad("I is not a whole number"))?;
        let count: usize = b.trim().parse().map_err(|_| bad("N is not a whole number"))?;
        if count == 0 {
            return Err(bad("N must be at least 1"));
        }
        if index == 0 || index > count {
            return Err(bad(&format!("shard {index} is out of range 1..={count}")));
        }
        Ok(Shard { index, count })
    }

    /// The variant indices of this shard among `n` variants.
    pub fn range(&self, n: usize) -> std::ops::Range<usize> {
        ((self.index - 1) * n / self.count)..(self.index * n / self.count)
    }

    /// Folder name below `DIR/shards/`.
    pub fn dir_name(&self) -> String {
        format!("{}_of_{}", self.index, self.count)
    }
}

/// The manifest file of a results folder.
pub const MANIFEST: &str = "study.json";

fn abs(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or_else(|_| p.to_path_buf()))
}

/// Write `DIR/study.json`.
pub fn write_manifest(dir: &Path, study: &Path, variants: usize, shards: Option<usize>, cache: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| InputError::Entity(format!("--out {}: cannot create: {e}", dir.display())))?;
    let v = serde_json::json!({"study": abs(study).display().to_string(), "variants": variants, "shards": shards, "cache": abs(cache).display().to_string()});
    let p = dir.join(MANIFEST);
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&v)?.as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?;
    Ok(())
}

/// Read `DIR/study.json`: (study file, cache).
pub fn read_manifest(dir: &Path) -> anyhow::Result<(PathBuf, PathBuf)> {
    let p = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&p).map_err(|e| InputError::Entity(format!("--merge {}: no {MANIFEST} ({e}); is it the --out folder of a --slurm or --shard run?", dir.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| InputError::in_file(&p, format!("not JSON: {e}")))?;
    let study = v["study"].as_str().ok_or_else(|| InputError::in_file(&p, "no 'study'"))?;
    let cache = v["cache"].as_str().unwrap_or("reductions/cache");
    Ok((PathBuf::from(study), PathBuf::from(cache)))
}

/// Options for `--shard`.
pub fn shard_options(out: &Path, shard: Shard, threads: usize, cache: &Path) -> StudyOptions {
    StudyOptions { out_dir: out.join("shards").join(shard.dir_name()), threads, cache_dir: cache.to_path_buf(), progress: true, plots: false, shard: Some(shard) }
}

/// What `--merge` found.
#[derive(Debug)]
pub struct Merged {
    /// Results by index.
    pub results: Vec<VariantResult>,
    /// Shard files read.
    pub files: Vec<PathBuf>,
    /// The merged CSV.
    pub csv: PathBuf,
    /// Plots written.
    pub plots: Vec<PathBuf>,
}

/// Collect `DIR/shards/*/results.jsonl` into `DIR/results.jsonl` and `DIR/results.csv` (and
/// the plots). Every variant of the design must be there; otherwise nothing is written.
pub fn merge(prep: &Prepared, dir: &Path, cache: &Path, plots: bool) -> anyhow::Result<Merged> {
    let sd = dir.join("shards");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&sd)
        .map_err(|e| InputError::Entity(format!("--merge {}: cannot read {}: {e}", dir.display(), sd.display())))?
        .filter_map(|e| e.ok().map(|e| e.path().join(JSONL)))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(InputError::Entity(format!("--merge {}: no shard results ({}/*/{JSONL})", dir.display(), sd.display())).into());
    }
    let mut all: BTreeMap<usize, VariantResult> = BTreeMap::new();
    for f in &files {
        for (i, r) in read_done(f, prep)? {
            if let Some(old) = all.get(&i) {
                let same = old.outputs.iter().zip(&r.outputs).all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
                if !same {
                    return Err(InputError::in_file(f, format!("variant {i} is also in another shard with other outputs")).into());
                }
            }
            all.entry(i).or_insert(r);
        }
    }
    let missing: Vec<usize> = (0..prep.variants.len()).filter(|i| !all.contains_key(i)).collect();
    if !missing.is_empty() {
        let show: Vec<String> = missing.iter().take(10).map(|i| i.to_string()).collect();
        return Err(anyhow::anyhow!(
            "--merge {}: {} of {} variants are missing (e.g. {}{}); rerun their shards (nothing was written)",
            dir.display(),
            missing.len(),
            prep.variants.len(),
            show.join(", "),
            if missing.len() > 10 { ", ..." } else { "" }
        ));
    }
    let results: Vec<VariantResult> = all.into_values().collect();
    let mut lines = String::new();
    for r in &results {
        lines += &super::jsonl_line(r, &prep.study);
        lines.push('\n');
    }
    let jsonl = dir.join(JSONL);
    crate::atomic_write::write_atomic(&jsonl, lines.as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", jsonl.display()))?;
    // Read back, exactly as a local run builds its CSV.
    let back: Vec<VariantResult> = read_done(&jsonl, prep)?.into_values().collect();
    let csv = dir.join(super::CSV);
    crate::atomic_write::write_atomic(&csv, csv_text(&prep.study, &back).as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", csv.display()))?;
    let plots = if plots { super::draw_plots(prep, &back, dir, cache)? } else { Vec::new() };
    Ok(Merged { results: back, files, csv, plots })
}

/// Slurm settings of `--slurm`.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// Number of array tasks (default: min(variants, 16)).
    pub shards: Option<usize>,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` per task, e.g. "01:00:00".
    pub time: Option<String>,
    /// CPUs per task (variants solved at once in a task).
    pub cpus_per_task: usize,
}

/// Single-quote a string for bash.
fn q(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The files written by `--slurm`.
#[derive(Debug)]
pub struct SlurmScripts {
    /// cache.sbatch, array.sbatch, merge.sbatch, submit.sh.
    pub files: Vec<PathBuf>,
    /// Number of shards.
    pub shards: usize,
}

/// Write the Slurm job scripts into `DIR/slurm/`: a cache job (every superelement, once), an
/// array of one task per shard that depends on it (`afterok`), and a merge job that depends
/// on the whole array; `submit.sh` submits the three in that order.
pub fn write_slurm(prep: &Prepared, study_path: &Path, dir: &Path, cache: &Path, o: &SlurmOptions) -> anyhow::Result<SlurmScripts> {
    let n = prep.variants.len();
    let shards = o.shards.unwrap_or(n.min(16));
    if shards == 0 || shards > n {
        return Err(InputError::Entity(format!("--shards {shards}: must be between 1 and the number of variants ({n})")).into());
    }
    let exe = std::env::current_exe().map(|p| abs(&p)).map_err(|e| anyhow::anyhow!("cannot find the rotorcms executable: {e}"))?;
    let (study, cache_abs) = (abs(study_path), abs(cache));
    write_manifest(dir, study_path, n, Some(shards), cache)?;
    let dir = abs(dir);
    let sdir = dir.join("slurm");
    std::fs::create_dir_all(sdir.join("logs")).map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", sdir.display()))?;
    let cwd = std::env::current_dir().map(|d| abs(&d)).unwrap_or_else(|_| dir.clone());
    let stem = study.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "study".into());
    let head = |name: &str, log: &str, cpus: usize| -> String {
        let mut h = format!("#!/bin/bash\n# Written by rotorcms study --slurm for {} ({n} variants, {shards} shards).\n", study.display());
        h += &format!("#SBATCH --job-name={name}-{stem}\n#SBATCH --output={}\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task={cpus}\n", sdir.join("logs").join(log).display());
        if let Some(p) = &o.partition {
            h += &format!("#SBATCH --partition={p}\n");
        }
        if let Some(t) = &o.time {
            h += &format!("#SBATCH --time={t}\n");
        }
        h += &format!("set -euo pipefail\ncd {}\nRCMS={}\n", q(&cwd.display().to_string()), q(&exe.display().to_string()));
        h
    };
    let cpus = o.cpus_per_task.max(1);
    let cache_job = head("rcms-cache", "cache-%j.out", cpus)
        + &format!("# Every superelement of the design, once; the array tasks only read them.\n\"$RCMS\" study {} --warm-cache --cache {}\n", q(&study.display().to_string()), q(&cache_abs.display().to_string()));
    let array_job = head("rcms-shard", "shard-%a-%A.out", cpus).replace("#SBATCH --ntasks=1\n", &format!("#SBATCH --ntasks=1\n#SBATCH --array=1-{shards}\n"))
        + &format!(
            "\"$RCMS\" study {} --shard \"${{SLURM_ARRAY_TASK_ID}}/{shards}\" --out {} --cache {} --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
            q(&study.display().to_string()),
            q(&dir.display().to_string()),
            q(&cache_abs.display().to_string())
        );
    let merge_job = head("rcms-merge", "merge-%j.out", 1) + &format!("\"$RCMS\" study --merge {} --cache {}\n", q(&dir.display().to_string()), q(&cache_abs.display().to_string()));
    let submit = format!(
        "#!/bin/bash\n# Submit the study: cache job, then the shard array after it (afterok), then the merge.\nset -euo pipefail\nD={}\ncache=$(sbatch --parsable \"$D/cache.sbatch\")\narray=$(sbatch --parsable --dependency=afterok:${{cache%%;*}} \"$D/array.sbatch\")\nmerge=$(sbatch --parsable --dependency=afterok:${{array%%;*}} \"$D/merge.sbatch\")\necho \"cache job ${{cache%%;*}}, array job ${{array%%;*}} ({shards} tasks), merge job ${{merge%%;*}}\"\necho \"${{merge%%;*}}\" > \"$D/merge_job_id\"\n",
        q(&sdir.display().to_string())
    );
    let mut files = Vec::new();
    for (name, text) in [("cache.sbatch", cache_job), ("array.sbatch", array_job), ("merge.sbatch", merge_job), ("submit.sh", submit)] {
        let p = sdir.join(name);
        crate::atomic_write::write_atomic(&p, text.as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755));
        }
        files.push(p);
    }
    Ok(SlurmScripts { files, shards })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_design_once() {
        for n in [1usize, 5, 64, 65] {
            for count in 1..=9 {
                let mut seen = vec![0; n];
                for index in 1..=count {
                    for i in (Shard { index, count }).range(n) {
                        seen[i] += 1;
                    }
                }
                assert!(seen.iter().all(|&c| c == 1), "n {n} count {count}");
            }
        }
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["5/4", "0/0", "0/3", "1", "a/2", "1/b", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert!(Shard::parse("5/4").unwrap_err().to_string().contains("out of range"));
    }
}
