//! Malformed system files and bad system-command arguments, through the binary: each must
//! exit with code 2 (input error), name the entity and the field on stderr, never panic, and
//! write no output file. The bad files are in tests/data/system_bad/ (copies of the SDLL141A
//! model with one fault each; the header comment of each file says which).

use std::path::PathBuf;
use std::process::Command;

fn bad(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/system_bad").join(name)
}

fn good() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/rotors/sdll141a/system.toml")
}

/// Superelement cache shared by the tests of this file (writes are atomic, so concurrent
/// tests may build the same entry).
fn cache() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("system_file_errors_cache")
}

/// A fresh output path that must stay absent.
fn out_path(tag: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("system_file_errors_out");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(format!("{tag}-{}.json", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

/// Run `rotorcms ARGS --cache C --json OUT` and check: exit code 2, no panic, every `expect`
/// substring on stderr, OUT not written.
fn expect_input_error(tag: &str, args: &[&str], expect: &[&str]) {
    let out = out_path(tag);
    let cache = cache();
    let o = Command::new(env!("CARGO_BIN_EXE_rotorcms"))
        .args(args)
        .arg("--cache")
        .arg(&cache)
        .arg("--json")
        .arg(&out)
        .output()
        .expect("run rotorcms");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked"), "{tag}: panic:\n{stderr}");
    assert_eq!(o.status.code(), Some(2), "{tag}: exit code {:?}, stderr:\n{stderr}", o.status.code());
    for e in expect {
        assert!(stderr.contains(e), "{tag}: stderr lacks {e:?}:\n{stderr}");
    }
    assert!(!out.exists(), "{tag}: {} was written despite the error", out.display());
}

/// `rotorcms modes BAD_FILE`.
fn bad_file(file: &str, expect: &[&str]) {
    let p = bad(file);
    assert!(p.exists(), "fixture {} missing", p.display());
    let mut e = vec![file];
    e.extend_from_slice(expect);
    expect_input_error(file, &["modes", p.to_str().unwrap()], &e);
}

// --- References to things that do not exist ---

#[test]
fn connector_to_unknown_body() {
    bad_file("unknown_body.toml", &["connector 'pin_b'", "b 'rotor.end_b' refers to unknown body 'rotor'"]);
}

#[test]
fn connector_to_unknown_interface() {
    bad_file("unknown_interface.toml", &["connector 'pin_b'", "b refers to unknown interface 'end_c' of part 'shaft'", "end_a", "end_b"]);
}

#[test]
fn frame_with_unknown_parent() {
    bad_file("unknown_frame_parent.toml", &["frame 'sleeve'", "parent 'housing' is not a frame"]);
}

#[test]
fn unknown_connector_law() {
    bad_file("unknown_law.toml", &["connector 'pin_b'", "law", "`springy`", "`linear`"]);
}

// --- Missing required fields ---

#[test]
fn part_without_recipe() {
    // Parse error: the line of the [[part]] table and the part's name.
    bad_file("part_without_recipe.toml", &["part_without_recipe.toml:18:", "part 'shaft'", "missing field `recipe`"]);
}

#[test]
fn connector_without_law() {
    bad_file("connector_without_law.toml", &["connector 'pin_b'", "missing field `law`"]);
}

#[test]
fn missing_operating_table() {
    bad_file("missing_operating.toml", &["missing field `operating`"]);
}

// --- Bad values ---

#[test]
fn units_not_si() {
    bad_file("units_mm.toml", &["units = \"mm\"", "\"SI\""]);
}

#[test]
fn negative_linear_stiffness() {
    bad_file("negative_stiffness.toml", &["connector 'pin_b'", "stiffness[1]", "must be >= 0"]);
}

#[test]
fn negative_rigid_mass() {
    bad_file("negative_mass.toml", &["rigid_body 'collar'", "mass -1.5", "must be > 0 kg"]);
}

#[test]
fn inertia_not_positive_semidefinite() {
    bad_file("inertia_not_psd.toml", &["rigid_body 'collar'", "inertia", "positive semi-definite"]);
}

#[test]
fn non_numeric_rigid_mass() {
    bad_file("non_numeric_mass.toml", &["non_numeric_mass.toml:46:", "rigid_body 'collar'", "\"heavy\"", "expected f64"]);
}

#[test]
fn non_numeric_connector_stiffness() {
    bad_file("non_numeric_stiffness.toml", &["connector 'pin_a'", "\"stiff\"", "expected f64"]);
}

// --- Kinematic tree and operating point ---

#[test]
fn cyclic_kinematic_tree() {
    bad_file("cyclic_frames.toml", &["frame 'a'", "cyclic"]);
}

#[test]
fn reference_rotor_does_not_spin() {
    bad_file("reference_not_spinning.toml", &["operating: reference 'stand'", "spin_axis"]);
}

// --- Duplicate names ---

#[test]
fn duplicate_connector_name() {
    bad_file("duplicate_connector.toml", &["connector 'pin_a'", "declared twice"]);
}

#[test]
fn rigid_body_named_like_a_part() {
    bad_file("duplicate_body.toml", &["rigid_body 'shaft'", "used twice"]);
}

#[test]
fn duplicate_frame_name() {
    bad_file("duplicate_frame.toml", &["frame 'shaft'", "declared twice"]);
}

// --- Typos (unknown fields) ---

#[test]
fn typo_in_part_field() {
    bad_file("typo_part_field.toml", &["typo_part_field.toml:21:", "part 'shaft'", "unknown field `recipie`", "`recipe`"]);
}

#[test]
fn typo_in_connector_law_field() {
    bad_file("typo_connector_field.toml", &["connector 'pin_b'", "unknown field `stifness`", "`stiffness`"]);
}

#[test]
fn typo_in_analysis_field() {
    bad_file("typo_analysis_field.toml", &["typo_analysis_field.toml:11:", "[analysis]", "unknown field `mode`", "`modes`"]);
}

// --- Command arguments ---

#[test]
fn system_file_not_found() {
    let p = bad("no_such_system.toml");
    expect_input_error("not_found", &["modes", p.to_str().unwrap()], &["no_such_system.toml", "cannot read"]);
}

#[test]
fn bad_speeds_strings() {
    let g = good();
    // `--speeds=...` so clap takes "-100:..." as the value, not as a flag.
    for (i, s) in ["0:6000", "6000:0:10", "0:six:10", "0:6000:1", "-100:6000:10", "0:6000:10:2", ""].iter().enumerate() {
        expect_input_error(&format!("speeds{i}"), &["campbell", g.to_str().unwrap(), &format!("--speeds={s}")], &["--speeds", &format!("'{s}'"), "FROM:TO:N"]);
    }
}

#[test]
fn unknown_campbell_reference() {
    let g = good();
    expect_input_error("reference", &["campbell", g.to_str().unwrap(), "--speeds", "0:6000:4", "--reference", "spindle"], &["--reference 'spindle'", "not a frame"]);
}

#[test]
fn unknown_frf_sensor() {
    let g = good();
    // Unknown output, then unknown input: the message names it and lists the known ones.
    expect_input_error("sensor_out", &["frf", g.to_str().unwrap(), "--in", "mid_y", "--out", "tip_z", "--fmax", "5", "--points", "4"], &["sensor 'tip_z'", "mid_y"]);
    expect_input_error("sensor_in", &["frf", g.to_str().unwrap(), "--in", "hammer", "--out", "mid_y", "--fmax", "5", "--points", "4"], &["sensor 'hammer'", "mid_y"]);
}

#[test]
fn unknown_frf_kind() {
    let g = good();
    expect_input_error("kind", &["frf", g.to_str().unwrap(), "--in", "mid_y", "--out", "mid_y", "--kind", "compliance"], &["--kind 'compliance'", "receptance"]);
}
