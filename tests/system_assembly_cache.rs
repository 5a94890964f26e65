//! The assembly cache of system updates (`system::linear::AssemblyCache`): a model rebuilt
//! with the nominal model's parts and other connector values is assembled on the cached
//! template bit for bit as a plain assembly, and its modes (with the template's eigen
//! analysis instead of the pattern-keyed one) are the same bits too; a model whose parts are
//! not the cached ones, or whose connector entries sit elsewhere (a connector disabled), is
//! assembled afresh, with the same result. The reference is the plain assembly itself: the claim is identity.

use rotorcms::study::ParamValue;
use rotorcms::study::apply::{apply, parse_path};
use rotorcms::system::SystemModel;
use rotorcms::system::linear::{AssemblyCache, LinearSystem, assemble, assemble_cached, modal_basis};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn mat_bits(a: &faer::Mat<f64>) -> Vec<u64> {
    (0..a.ncols()).flat_map(|j| (0..a.nrows()).map(move |i| a[(i, j)].to_bits())).collect()
}

fn assert_same(a: &LinearSystem, b: &LinearSystem, what: &str) {
    for (x, y, m) in [(&a.k, &b.k, "K"), (&a.m, &b.m, "M"), (&a.c, &b.c, "C")] {
        assert_eq!(x.symbolic().col_ptr(), y.symbolic().col_ptr(), "{what}: {m} column pointers");
        assert_eq!(x.symbolic().row_idx(), y.symbolic().row_idx(), "{what}: {m} row indices");
        assert!(bits(x.val()) == bits(y.val()), "{what}: {m} values differ");
    }
    assert_eq!(a.spin.len(), b.spin.len(), "{what}: spin terms");
    for (s, t) in a.spin.iter().zip(&b.spin) {
        assert_eq!(s.ratio.to_bits(), t.ratio.to_bits(), "{what}: spin ratio of {}", s.body);
        assert!(mat_bits(&s.g) == mat_bits(&t.g), "{what}: G of {}", s.body);
    }
}

#[test]
fn cached_assembly_and_modes_equal_the_plain_ones_bit_for_bit() {
    let system = root().join("substructures/coring_tool.toml");
    let cache_dir = root().join("reductions/cache");
    let text = std::fs::read_to_string(&system).unwrap();
    let nominal = SystemModel::from_str(&text, &system, &cache_dir, None, &|_| {}).unwrap();
    let ss = nominal.spec.analysis.stress_stiffening;
    let cache = AssemblyCache::new();
    let first = assemble_cached(&nominal, ss, &[], &cache).unwrap();
    assert!(first.template.is_some(), "the first assembly keeps its template");
    assert_same(&assemble(&nominal, ss, &[]).unwrap(), &first, "nominal");

    // Other connector values, the nominal's parts (as every evaluation of an update).
    let mut t: toml::Table = toml::from_str(&text).unwrap();
    apply(&mut t, &parse_path("connector.hand_arm.stiffness[0]").unwrap(), &ParamValue::Num(3.1e4), false).unwrap();
    apply(&mut t, &parse_path("connector.hand_arm.damping[1]").unwrap(), &ParamValue::Num(150.0), false).unwrap();
    apply(&mut t, &parse_path("connector.rubber_joint.k_lateral").unwrap(), &ParamValue::Num(2.2e6), false).unwrap();
    let changed_text = toml::to_string(&t).unwrap();
    let changed = SystemModel::from_str_reusing(&changed_text, &system, &cache_dir, None, &|_| {}, Some(&nominal)).unwrap();
    let plain = assemble(&changed, ss, &[]).unwrap();
    let cached = assemble_cached(&changed, ss, &[], &cache).unwrap();
    assert!(plain.template.is_none());
    assert!(cached.template.is_some(), "same parts: assembled on the template");
    assert!(bits(first.k.val()) != bits(cached.k.val()), "the connector change must show in K");
    assert!(bits(first.c.val()) != bits(cached.c.val()), "the damper change must show in C");
    assert_same(&plain, &cached, "changed connectors");

    let (n_modes, full) = (changed.spec.analysis.modes, changed.spec.analysis.full_limit);
    let (bp, bc) = (modal_basis(&plain, n_modes, full).unwrap(), modal_basis(&cached, n_modes, full).unwrap());
    assert!(bits(&bp.frequencies_hz) == bits(&bc.frequencies_hz), "frequencies differ");
    assert!(mat_bits(&bp.phi) == mat_bits(&bc.phi), "mode shapes differ");

    // Parts reduced/loaded afresh (other superelement objects): plain assembly, same result.
    let fresh = SystemModel::from_str(&changed_text, &system, &cache_dir, None, &|_| {}).unwrap();
    let f = assemble_cached(&fresh, ss, &[], &cache).unwrap();
    assert!(f.template.is_none(), "other parts: no template");
    assert_same(&plain, &f, "fresh parts");

    // A connector left out: its scattered entries are missing, so the values are assembled
    // afresh; the template (for its eigen analysis) comes along only if K's and M's patterns
    // are still its own (the hand acts on DOFs inside part blocks: they are).
    let without = vec!["hand_arm".to_string()];
    let w = assemble_cached(&changed, ss, &without, &cache).unwrap();
    let same_pattern = |a: &faer::sparse::SparseColMat<usize, f64>, b: &faer::sparse::SparseColMat<usize, f64>| a.symbolic().col_ptr() == b.symbolic().col_ptr() && a.symbolic().row_idx() == b.symbolic().row_idx();
    assert_eq!(w.template.is_some(), same_pattern(&w.k, &first.k) && same_pattern(&w.m, &first.m));
    assert!(bits(w.k.val()) != bits(plain.k.val()), "leaving the hand out must show in K");
    assert_same(&assemble(&changed, ss, &without).unwrap(), &w, "hand left out");
}
