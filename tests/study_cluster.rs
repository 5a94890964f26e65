//! Studies on a cluster, on SDLL141A (simply supported spinning shaft from solids): shards
//! and their merge against the local run (byte for byte), full-precision thread
//! independence, Slurm scripts, a killed and restarted run, a mesh parameter against the
//! beam law f ~ d, and bad input (unknown path, empty range, shard out of range, cache not
//! writable) failing before anything is written.

use rotorcms::study::{self, Study, StudyOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn system() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/rotors/sdll141a/system.toml")
}

/// One cache per test (the cache's temporary names are per process; tests run in threads).
fn cache(t: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cluster_cache_{t}"))
}

fn out(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cluster_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

const BODY: &str = r#"
analyses = ["modes", "campbell"]
[[parameter]]
path = "connector.pin_a.stiffness[0]"
values = [1e6, 1e8, 1e12]
[[parameter]]
path = "connector.pin_a.stiffness[1]"
values = [1e6, 1e12]
[campbell]
speeds_rpm = [0.0, 20000.0, 31]
[[output]]
name = "n1"
kind = "first_critical_rpm"
order = "1x shaft"
[[output]]
name = "f_shaft"
kind = "mode_hz"
part = "shaft"
"#;

/// A study file on disk (the CLI and the merge need one).
fn study_file(dir: &Path, body: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let f = dir.join("study.toml");
    std::fs::write(&f, format!("system = {:?}\n{body}", system().display().to_string())).unwrap();
    f
}

fn rcms(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_rotorcms")).args(args).output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout).into(), String::from_utf8_lossy(&o.stderr).into())
}

fn outputs_bits(jsonl: &Path) -> Vec<(u64, Vec<u64>)> {
    let mut v: Vec<(u64, Vec<u64>)> = std::fs::read_to_string(jsonl)
        .unwrap()
        .lines()
        .map(|l| {
            let j: serde_json::Value = serde_json::from_str(l).unwrap();
            let o = j["outputs"].as_object().unwrap();
            (j["index"].as_u64().unwrap(), o.values().map(|x| x.as_f64().unwrap_or(f64::NAN).to_bits()).collect())
        })
        .collect();
    v.sort();
    v
}

#[test]
fn shards_merge_to_the_local_run_exactly() {
    let d = out("merge");
    let f = study_file(&d, BODY);
    let c = cache("merge");
    let (cs, fs) = (c.to_str().unwrap(), f.to_str().unwrap());
    let local = d.join("local");
    let (code, _, err) = rcms(&["study", fs, "--out", local.to_str().unwrap(), "--cache", cs, "--threads", "1"]);
    assert_eq!(code, 0, "{err}");
    let local2 = d.join("local2");
    let (code, _, err) = rcms(&["study", fs, "--out", local2.to_str().unwrap(), "--cache", cs, "--threads", "2"]);
    assert_eq!(code, 0, "{err}");
    // Full precision, not only the CSV's 10 digits: 1 and 2 threads agree bit for bit.
    assert_eq!(outputs_bits(&local.join(study::JSONL)), outputs_bits(&local2.join(study::JSONL)));

    // Three shards of 6 variants (2 each), merged.
    let cl = d.join("cluster");
    let cls = cl.to_str().unwrap();
    for i in 1..=3 {
        let (code, _, err) = rcms(&["study", fs, "--shard", &format!("{i}/3"), "--out", cls, "--cache", cs, "--threads", "1"]);
        assert_eq!(code, 0, "shard {i}: {err}");
        let n = std::fs::read_to_string(cl.join(format!("shards/{i}_of_3/results.jsonl"))).unwrap().lines().count();
        assert_eq!(n, 2, "shard {i}");
    }
    // A merge before all shards exist fails and writes nothing: checked below on a copy.
    let (code, out_, err) = rcms(&["study", "--merge", cls, "--cache", cs]);
    assert_eq!(code, 0, "{out_}{err}");
    let a = std::fs::read(local.join(study::CSV)).unwrap();
    let b = std::fs::read(cl.join(study::CSV)).unwrap();
    assert_eq!(String::from_utf8_lossy(&a), String::from_utf8_lossy(&b));
    assert_eq!(outputs_bits(&local.join(study::JSONL)), outputs_bits(&cl.join(study::JSONL)));
    for p in ["main_effects.png", "tornado.png", "campbell_variants.png"] {
        let b = std::fs::read(cl.join(p)).unwrap();
        assert!(b.len() > 1000 && &b[..4] == b"\x89PNG", "{p}");
    }

    // Missing shard: error naming the missing variants, no results written.
    let part = d.join("partial");
    std::fs::create_dir_all(part.join("shards/1_of_3")).unwrap();
    std::fs::copy(cl.join("study.json"), part.join("study.json")).unwrap();
    std::fs::copy(cl.join("shards/1_of_3/results.jsonl"), part.join("shards/1_of_3/results.jsonl")).unwrap();
    let (code, _, err) = rcms(&["study", "--merge", part.to_str().unwrap(), "--cache", cs]);
    assert_ne!(code, 0);
    assert!(err.contains("4 of 6 variants are missing") && err.contains("nothing was written"), "{err}");
    assert!(!part.join(study::CSV).exists() && !part.join(study::JSONL).exists());
}

#[test]
fn slurm_scripts_chain_cache_array_and_merge() {
    let d = out("slurm");
    let f = study_file(&d, BODY);
    let c = cache("slurm");
    let o = d.join("o");
    let (code, stdout, err) = rcms(&["study", f.to_str().unwrap(), "--slurm", "--shards", "4", "--out", o.to_str().unwrap(), "--cache", c.to_str().unwrap(), "--partition", "batch", "--time", "00:30:00"]);
    assert_eq!(code, 0, "{stdout}{err}");
    let array = std::fs::read_to_string(o.join("slurm/array.sbatch")).unwrap();
    assert!(array.contains("#SBATCH --array=1-4") && array.contains("--shard \"${SLURM_ARRAY_TASK_ID}/4\""), "{array}");
    assert!(array.contains("#SBATCH --partition=batch") && array.contains("#SBATCH --time=00:30:00"));
    let cache_job = std::fs::read_to_string(o.join("slurm/cache.sbatch")).unwrap();
    assert!(cache_job.contains("--warm-cache"), "{cache_job}");
    let submit = std::fs::read_to_string(o.join("slurm/submit.sh")).unwrap();
    assert!(submit.contains("--dependency=afterok:${cache%%;*}") && submit.contains("--dependency=afterok:${array%%;*}"), "{submit}");
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(o.join("study.json")).unwrap()).unwrap();
    assert_eq!((m["variants"].as_u64(), m["shards"].as_u64()), (Some(6), Some(4)));
    // More shards than variants is refused.
    let (code, _, err) = rcms(&["study", f.to_str().unwrap(), "--slurm", "--shards", "7", "--out", d.join("o7").to_str().unwrap(), "--cache", c.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--shards 7") && !d.join("o7").exists(), "{err}");
}

#[test]
fn killed_run_restarts_without_recomputing_finished_variants() {
    let d = out("kill");
    let f = study_file(&d, BODY);
    let c = cache("kill");
    let o = d.join("o");
    let jl = o.join(study::JSONL);
    // Warm the cache first so the kill lands among variants.
    let (code, _, err) = rcms(&["study", f.to_str().unwrap(), "--warm-cache", "--cache", c.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rotorcms"))
        .args(["study", f.to_str().unwrap(), "--out", o.to_str().unwrap(), "--cache", c.to_str().unwrap(), "--threads", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let lines = |p: &Path| std::fs::read_to_string(p).map(|t| t.lines().filter(|l| l.ends_with('}')).count()).unwrap_or(0);
    while lines(&jl) < 2 && t0.elapsed().as_secs() < 300 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let done = lines(&jl);
    assert!((2..6).contains(&done), "killed after {done} variants");
    let before = std::fs::read_to_string(&jl).unwrap();
    let (code, stdout, err) = rcms(&["study", f.to_str().unwrap(), "--out", o.to_str().unwrap(), "--cache", c.to_str().unwrap(), "--threads", "2"]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains(&format!("{} computed", 6 - done)) && stdout.contains(&format!("{done} resumed")), "{stdout}");
    // The finished lines are untouched.
    assert!(std::fs::read_to_string(&jl).unwrap().starts_with(before.trim_end_matches(|ch| ch != '\n')));
}

#[test]
fn mesh_parameter_follows_the_beam_law() {
    // Shaft diameter 50 -> 60 mm: each diameter is its own superelement; the first bending
    // pair of a slender solid shaft scales with d (sqrt(EI / rho A) ~ d), within shear and
    // rotary-inertia effects of ~1 % at L/d = 15..18.
    let body = r#"
analyses = ["modes"]
[[parameter]]
path = "part.shaft.mesh.segment[0].outer_diameter"
values = [0.05, 0.06]
[[output]]
name = "f_shaft"
kind = "mode_hz"
part = "shaft"
"#;
    let d = out("mesh");
    let c = cache("mesh");
    let st = Study::from_str(&format!("system = {:?}\n{body}", system().display().to_string()), &d.join("s.toml")).unwrap();
    let prep = study::prepare(st).unwrap();
    assert!(prep.has_mesh_parameters());
    assert_eq!(prep.cache_variants().len(), 2);
    let s = study::run(&prep, &StudyOptions { out_dir: d.clone(), threads: 2, cache_dir: c.clone(), progress: false, plots: false, shard: None }).unwrap();
    let (f5, f6) = (s.results[0].outputs[0], s.results[1].outputs[0]);
    assert!((f5 - 122.291).abs() < 0.01 * 122.291, "d 50 mm: {f5} Hz vs Code_Aster 122.291 Hz");
    assert!((f6 / f5 - 1.2).abs() < 0.02 * 1.2, "ratio {} vs 1.2", f6 / f5);
    let parts: Vec<_> = std::fs::read_dir(study::parts_dir(&c)).unwrap().collect();
    assert_eq!(parts.len(), 2, "one edited definition per diameter");
    // A key the part definition does not have is an error naming it.
    let bad = body.replace("outer_diameter\"", "outer_diametr\"");
    let st = Study::from_str(&format!("system = {:?}\n{bad}", system().display().to_string()), &d.join("s.toml")).unwrap();
    let e = format!("{:#}", study::prepare(st).err().unwrap());
    assert!(e.contains("parameter 1") && e.contains("no key 'outer_diametr'") && e.contains("outer_diameter"), "{e}");
}

#[test]
fn bad_input_fails_before_anything_is_written() {
    let d = out("bad");
    std::fs::create_dir_all(&d).unwrap();
    let c = cache("bad");
    let cs = c.to_str().unwrap();
    let o = d.join("o");
    let os = o.to_str().unwrap();
    let cases: &[(&str, &[&str])] = &[
        // Unknown parameter path.
        (&BODY.replace("pin_a.stiffness[0]", "pin_x.stiffness[0]"), &["parameter 1", "no connector 'pin_x'", "pin_a"]),
        (&BODY.replace("connector.pin_a.stiffness[0]", "bogus.pin_a.stiffness"), &["parameter 1", "unknown section 'bogus'"]),
        // Empty ranges.
        (&BODY.replace("values = [1e6, 1e8, 1e12]", "range = [2.0, 2.0]\nlevels = 3"), &["parameter 1", "lo < hi"]),
        (&BODY.replace("values = [1e6, 1e8, 1e12]", "values = []"), &["parameter 1", "non-empty"]),
    ];
    for (i, (body, want)) in cases.iter().enumerate() {
        let f = d.join(format!("s{i}.toml"));
        std::fs::write(&f, format!("system = {:?}\n{body}", system().display().to_string())).unwrap();
        let (code, _, err) = rcms(&["study", f.to_str().unwrap(), "--out", os, "--cache", cs]);
        assert_eq!(code, 2, "case {i}: {err}");
        for w in *want {
            assert!(err.contains(w), "case {i}: '{w}' not in: {err}");
        }
        assert!(!o.exists(), "case {i}: output written");
    }
    let f = study_file(&d.join("good"), BODY);
    let fs = f.to_str().unwrap();
    for sh in ["5/4", "0/0", "0/4", "2", "x/3"] {
        let (code, _, err) = rcms(&["study", fs, "--shard", sh, "--out", os, "--cache", cs]);
        assert_eq!(code, 2, "--shard {sh}: {err}");
        assert!(err.contains(&format!("--shard '{sh}'")), "{err}");
        assert!(!o.exists(), "--shard {sh}: output written");
    }
    // A cache directory that cannot be written (its parent is a file; the tests run as root,
    // where permission bits would not stop a write).
    let blocker = d.join("a_file");
    std::fs::write(&blocker, b"x").unwrap();
    let bad_cache = blocker.join("cache");
    for extra in [&[][..], &["--shard", "1/2"][..], &["--slurm"][..], &["--warm-cache"][..]] {
        let mut args = vec!["study", fs, "--out", os, "--cache", bad_cache.to_str().unwrap()];
        args.extend_from_slice(extra);
        let (code, _, err) = rcms(&args);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert!(err.contains("cache directory") && err.contains("not writable"), "{err}");
        assert!(!o.exists(), "{extra:?}: output written");
    }
    // --merge of a folder that is not a results folder.
    let (code, _, err) = rcms(&["study", "--merge", d.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("study.json"), "{err}");
}
