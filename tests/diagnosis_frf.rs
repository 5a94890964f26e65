//! The FRF path of the part-level diagnosis, end to end on one withheld effect.
//!
//! Independent reference: the truth is known by construction (a finer mesh of the bench part
//! with a 5 % ring mass at z = 0.20 m). FRFs at 30 triaxial points for four excitation DOFs are
//! synthesized from its modes with 0.5 % complex noise and 1 % calibration gains, identified by
//! pLSCF + LSFD, typed from the identified shapes; the diagnosis (which never sees the truth)
//! must name the added mass, place it within 20 mm (the acceptance's tolerance) and shrink the
//! gap by at least 80 %. The identification must find the band's modes with their types.

use rotorcms::diagnosis::EffectKind;
use rotorcms::diagnosis::bench::{BenchOptions, BenchSetup, Rng, Truth};

#[test]
fn frf_added_mass_is_named_located_and_explained() {
    // Three candidates (a mass-like global one, the right one, another local one) keep it fast.
    let bo = BenchOptions { effects: vec![EffectKind::Density, EffectKind::AddedMass, EffectKind::LocalStiffnessLoss], ..Default::default() };
    let setup = BenchSetup::new(&bo).unwrap();
    let truth = Truth { effect: Some(EffectKind::AddedMass), values: vec![0.05 * setup.nominal.mass_kg, 0.20] };
    let mut rng = Rng::new(3);
    let r = setup.case(0, &truth, &mut rng, &|l| eprintln!("{l}")).unwrap();
    let info = r.frf.clone().expect("FRF setting");
    // Identification: at most one band mode lost (the band edge), types as the truth's,
    // frequencies far better than the 0.5 % FRF noise.
    assert!(info.identified + 1 >= info.truth_in_band, "identified {} of {} ({:?})", info.identified, info.truth_in_band, info.missed);
    assert_eq!(info.typing_mismatches, 0, "types {:?}", info.types);
    assert!(info.frequency_error_rms_pct < 0.05, "frequency error {} %", info.frequency_error_rms_pct);
    assert!(info.noise_pct > 0.0 && info.noise_pct < 0.5, "noise {} %", info.noise_pct);
    assert_eq!(r.diagnosed, "added_mass", "{r:?}");
    let dz = r.location_error_m.expect("a local effect named right has a location");
    assert!(dz <= 0.020, "located {dz} m off");
    assert!(r.gap_before_rms_pct > 1.0, "a 5 % ring mass must make a gap: {r:?}");
    assert!(r.shrink_pct >= 80.0, "shrink {} %", r.shrink_pct);
}

#[test]
#[ignore = "slow (125 s under load on 2026-12-22, passed: the outer diameter is fitted on the exact model, not the surrogate); the identification misses the ovalization mode 0.8 % below the longitudinal one, which the MAC-repaired pairing (chosen when it fits better) now handles (it shrank 50 % before); run with --ignored"]
fn frf_thicker_wall_is_explained() {
    // The outer surface 0.34 mm out (OD 40 -> 40.68 mm): with the nominal 4 mm radial element
    // size a regenerated wall gets a second element layer, a jump of the model's own
    // discretization; the effect must act continuously and the gap shrink by at least 80 %.
    let bo = BenchOptions { effects: vec![EffectKind::YoungsModulus, EffectKind::OuterDiameter], ..Default::default() };
    let setup = BenchSetup::new(&bo).unwrap();
    let truth = Truth { effect: Some(EffectKind::OuterDiameter), values: vec![setup.nominal.outer_diameter + 0.00068] };
    let mut rng = Rng::new(5);
    let r = setup.case(0, &truth, &mut rng, &|l| eprintln!("{l}")).unwrap();
    assert_eq!(r.diagnosed, "outer_diameter", "{r:?}");
    assert!(r.gap_before_rms_pct > 1.0, "{r:?}");
    assert!(r.shrink_pct >= 80.0, "shrink {} %", r.shrink_pct);
}
