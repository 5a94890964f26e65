//! In-situ balancing of the default model (issue 5 (e), dissertation 7.2.1): the imbalance
//! identified from linear run-ups (1x phasor against the absolute shaft angle, trial mass,
//! secant steps) must equal the file's crown imbalance, and the balancing mass must remove the
//! first (shaft 1x) resonance while the sleeve (tumble) resonance stays.

use rotorcms::system::balance::{balance, BalanceOptions};
use rotorcms::system::commands::{solve, SystemOptions};
use std::path::Path;

#[test]
fn balancing_mass_removes_the_first_resonance_and_keeps_the_tumble_one() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let so = SystemOptions { cache_dir: root.join("reductions/cache"), ..Default::default() };
    let mut s = solve(&root.join("substructures/coring_tool.toml"), &so, &|_: &str| {}).expect("default model solves");
    let out = std::env::temp_dir().join(format!("rotorcms_test_balance_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let r = balance(&mut s, &so, &BalanceOptions::default(), &out).unwrap();
    eprintln!("{}", rotorcms::system::balance::format_report(&r));
    // Identification against the file (independent: the file's mass times its radius about
    // the shaft axis). 2 %: the added masses detune the resonance by ~0.1 %, which the secant
    // steps absorb only up to the stopping point.
    let (u, uf) = (r.identified_kg_m_deg, r.file_kg_m_deg);
    assert!((u[0] / uf[0] - 1.0).abs() < 0.02, "identified {:.4e} kg m vs file {:.4e}", u[0], uf[0]);
    let dang = ((u[1] - uf[1] + 540.0) % 360.0) - 180.0;
    assert!(dang.abs() < 2.0, "identified angle {:.2} deg vs file {:.2} deg", u[1], uf[1]);
    let peak = |l: &str| r.peaks.iter().find(|p| p.label == l).unwrap_or_else(|| panic!("no peak {l}: {:?}", r.peaks));
    // The forward whirl is what the imbalance drives: removed by > 50x (measured 70.8x: its peak moves to 5025 rpm, away from the 5250 rpm where it is nulled).
    let f = peak("1x shaft forward whirl");
    assert!(f.reduction_factor > 50.0, "forward 1x whirl only reduced {:.1}x", f.reduction_factor);
    // The tip's vertical 1x order (forward + backward whirl of the anisotropic support): > 10x.
    let y = peak("1x shaft");
    assert!(y.reduction_factor > 10.0, "tip 1x order only reduced {:.1}x", y.reduction_factor);
    // The tumble (sleeve 1x) resonance stays within 3 %.
    let t = peak("1x sleeve");
    assert!((t.reduction_factor - 1.0).abs() < 0.03, "sleeve resonance changed by {:.1}x", t.reduction_factor);
    assert!(out.join("balancing.png").metadata().map(|m| m.len() > 1000).unwrap_or(false));
    let _ = std::fs::remove_dir_all(&out);
}
