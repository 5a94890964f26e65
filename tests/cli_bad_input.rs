//! Every malformed file of tests/data/bad/ run through the real binary (`rotorcms check` and
//! `rotorcms modal`): a non-zero exit that is not a panic (101), and a message naming the file
//! with a line, byte offset or the offending entity.

use std::path::PathBuf;
use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorcms")).args(args).output().expect("binary runs");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).to_string())
}

#[test]
fn malformed_meshes_give_located_errors_and_nonzero_exit() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        let ext = p.extension().map(|e| e.to_string_lossy().to_string()).unwrap_or_default();
        if ext != "inp" && ext != "msh" {
            continue;
        }
        n += 1;
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        for cmd in ["check", "modal"] {
            let (code, err) = run(&[cmd, p.to_str().unwrap(), "--material", "210e9,0.3,7850"]);
            assert!(code != 0 && code != 101, "{cmd} {name}: exit {code}, stderr {err}");
            assert!(!err.contains("panicked"), "{cmd} {name} panicked: {err}");
            assert!(err.contains(&name), "{cmd} {name}: message does not name the file: {err}");
            let located = err.contains(&format!("{name}:"))
                || err.contains("element ")
                || err.contains("node ")
                || err.contains("byte");
            assert!(located, "{cmd} {name}: no line or entity in: {err}");
        }
    }
    assert!(n >= 15, "corpus has {n} files");
}

#[test]
fn bad_arguments_are_input_errors() {
    let deck = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/abaqus_block/blockC3D20.inp");
    let d = deck.to_str().unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let (bit, table) = (root.join("substructures/core_bit_thesis.toml"), root.join("tests/data/updating/core_bit_table_6_1.toml"));
    for args in [
        vec!["modal", d, "--fmax", "-5"],
        vec!["modal", d, "--material", "1,2"],
        vec!["modal", "does_not_exist.inp"],
        vec!["modal", d, "--modes", "abc"],
        vec!["reduce", d, "--interface", "x=rbe9:SET-1"],
        vec!["reduce", d, "--interface", "x=rbe3:NO_SUCH_SET"],
        vec!["reduce", d],
        // The calibration prior is a run-up option: on modes it would be silently unused.
        vec!["diagnose", bit.to_str().unwrap(), "--measured", table.to_str().unwrap(), "--calibration-pct", "1"],
        // A case number beyond the run, and --only on the system benches (part level only).
        vec!["diagnose-bench", "--cases", "3", "--only", "1,7"],
        vec!["diagnose-bench", "--system", "substructures/coring_tool.toml", "--only", "1"],
    ] {
        let (code, err) = run(&args);
        assert_eq!(code, 2, "{args:?}: exit {code}: {err}");
        assert!(!err.contains("panicked"));
    }
}

#[test]
fn swapped_corner_nodes_are_found_by_the_nodal_jacobian_check() {
    let deck = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/calculix_tube/tube_coarse_freq.inp");
    let mut mesh = rotorcms::mesh::load::load_mesh(&deck, None).unwrap().mesh;
    assert!(rotorcms::fe::node_jacobian::node_jacobian_problems(&mesh, 0.0).is_empty());
    mesh.elements[7].nodes.swap(0, 1);
    let p = rotorcms::fe::node_jacobian::node_jacobian_problems(&mesh, 0.0);
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].element, mesh.elements[7].id);
}
