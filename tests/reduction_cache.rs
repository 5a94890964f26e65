//! Superelement cache: hits, content keys that change with inputs, and rejection of truncated,
//! corrupted and foreign files (which are rebuilt, never used).

mod common;
use common::*;
use rotorcms::mesh::load::load_mesh;
use rotorcms::reduction::cache::{CacheOutcome, Rejection, cached_reduce, content_key, decode};
use rotorcms::reduction::coupling::{CouplingKind, Interface};
use rotorcms::reduction::craig_bampton::{ModeSelection, ReductionSettings};

fn setup() -> (rotorcms::mesh::Mesh, Vec<Interface>, ReductionSettings) {
    let mesh = load_mesh(&reference_dir().join("abaqus_block/blockC3D20.inp"), None).unwrap().mesh;
    let tip: Vec<usize> = (0..mesh.node_count()).filter(|&i| (mesh.coords[i][0] - 4.0).abs() < 1e-9).collect();
    let root: Vec<usize> = (0..mesh.node_count()).filter(|&i| mesh.coords[i][0].abs() < 1e-9).collect();
    let itf = vec![
        Interface { name: "root".into(), kind: CouplingKind::Rbe3, nodes: root },
        Interface { name: "tip".into(), kind: CouplingKind::Rbe3, nodes: tip },
    ];
    (mesh, itf, ReductionSettings { modes: ModeSelection::Count(6), clamp_nodes: vec![], frame_interface: None, spin_axis: None, residual_vectors: vec![] })
}

fn tmpdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rotorcms-cache-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn second_reduce_is_a_hit_with_identical_matrices() {
    let (mesh, itf, st) = setup();
    let dir = tmpdir("hit");
    let (a, o1, p) = cached_reduce(&dir, "block", &mesh, &itf, &st, &|_| {}, &|_| {}).unwrap();
    let (b, o2, p2) = cached_reduce(&dir, "block", &mesh, &itf, &st, &|_| {}, &|_| {}).unwrap();
    assert_eq!((o1, o2), (CacheOutcome::Built, CacheOutcome::Hit));
    assert_eq!(p, p2);
    assert_eq!(a.k, b.k);
    assert_eq!(a.m, b.m);
    // No temporary files are left behind by the atomic write.
    let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().contains(".tmp")).collect();
    assert!(leftovers.is_empty());
}

#[test]
fn key_changes_with_material_interface_and_settings() {
    let (mesh, itf, st) = setup();
    let k0 = content_key(&mesh, &itf, &st);
    let mut m2 = mesh.clone();
    m2.materials[0].youngs_modulus *= 1.0 + 1e-12;
    assert_ne!(k0, content_key(&m2, &itf, &st));
    let mut i2 = itf.clone();
    i2[1].kind = CouplingKind::Rbe2;
    assert_ne!(k0, content_key(&mesh, &i2, &st));
    let mut i3 = itf.clone();
    i3[1].nodes.pop();
    assert_ne!(k0, content_key(&mesh, &i3, &st));
    let st2 = ReductionSettings { modes: ModeSelection::Count(7), ..st.clone() };
    assert_ne!(k0, content_key(&mesh, &itf, &st2));
    assert_eq!(k0, content_key(&mesh.clone(), &itf.clone(), &st.clone()));
}

#[test]
fn truncated_flipped_and_foreign_files_are_rebuilt() {
    let (mesh, itf, st) = setup();
    let dir = tmpdir("bad");
    let (good, _, path) = cached_reduce(&dir, "block", &mesh, &itf, &st, &|_| {}, &|_| {}).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let key = content_key(&mesh, &itf, &st);
    // Truncated.
    assert_eq!(decode(&bytes[..bytes.len() / 2], Some(&key)).err(), Some(Rejection::Truncated));
    // One flipped byte in the payload.
    let mut flipped = bytes.clone();
    let i = flipped.len() - 100;
    flipped[i] ^= 0x20;
    assert_eq!(decode(&flipped, Some(&key)).err(), Some(Rejection::Corrupt));
    // Foreign file.
    assert_eq!(decode(b"PNG....not a superelement....", Some(&key)).err(), Some(Rejection::BadMagic));
    // Stale key.
    let mut other = key;
    other[0] ^= 1;
    assert_eq!(decode(&bytes, Some(&other)).err(), Some(Rejection::Stale));
    for damaged in [bytes[..bytes.len() - 7].to_vec(), flipped, b"garbage".to_vec(), Vec::new()] {
        std::fs::write(&path, &damaged).unwrap();
        let warned = std::cell::Cell::new(false);
        let (se, outcome, _) = cached_reduce(&dir, "block", &mesh, &itf, &st, &|_| warned.set(true), &|_| {}).unwrap();
        assert_eq!(outcome, CacheOutcome::Rebuilt);
        assert!(warned.get(), "a rejected file is reported");
        assert_eq!(se.k, good.k);
        // The rebuilt file is valid again.
        assert!(decode(&std::fs::read(&path).unwrap(), Some(&key)).is_ok());
    }
}

#[test]
fn bulk_sections_load_on_first_use_and_equal_the_built_matrices() {
    use rotorcms::reduction::cache::open_file;
    let (mesh, itf, st) = setup();
    let dir = tmpdir("lazy");
    let (built, _, path) = cached_reduce(&dir, "block", &mesh, &itf, &st, &|_| {}, &|_| {}).unwrap();
    let key = content_key(&mesh, &itf, &st);
    let opened = open_file(&path, Some(&key)).unwrap().unwrap();
    assert!(!opened.recovery.is_loaded(), "the recovery stays on disk until used");
    assert_eq!(opened.recovery.get().unwrap(), built.recovery.get().unwrap());
    assert!(opened.recovery.is_loaded());
    // A flipped byte in the first and in the last section byte is caught when the file is opened.
    let bytes = std::fs::read(&path).unwrap();
    for i in [100, bytes.len() - 1] {
        let mut b = bytes.clone();
        b[i] ^= 0x01;
        std::fs::write(&path, &b).unwrap();
        assert_eq!(open_file(&path, Some(&key)).unwrap().err(), Some(Rejection::Corrupt), "flip at byte {i}");
    }
    // A file changed after it was opened (same length) is caught when the section is read.
    std::fs::write(&path, &bytes).unwrap();
    let lazy = open_file(&path, Some(&key)).unwrap().unwrap();
    let mut b = bytes.clone();
    // The recovery is the first section, right after the 92-byte header and the payload.
    let payload_len = u64::from_le_bytes(bytes[76..84].try_into().unwrap()) as usize;
    b[92 + payload_len + 10] ^= 0x01;
    std::fs::write(&path, &b).unwrap();
    let err = lazy.recovery.get().unwrap_err().to_string();
    assert!(err.contains(&path.display().to_string()) && err.contains("rebuild"), "{err}");
}
