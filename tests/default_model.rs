//! The default model (substructures/coring_tool.toml) has the dynamics the issue asks for, as
//! in the dissertation's machine (chapters 6.2, 7.1): the first global pair is a bending of the
//! drive shaft against the rest of the machine, slightly split by the hand, crossed first by the
//! shaft's 1x order and later by the sleeve's inside the speed range; the sensor rig's bending
//! lies about three times higher; the second bending lies well above the speed range; the hand
//! adds damping at the core bit tip. Also: the assembled system stores no strain energy under
//! rigid-body motion except in connectors to ground (an independent check of placements, couplings
//! and ties). Uses the repository's superelement cache, as `cargo run --release` does.

use rotorcms::system::commands::{SystemOptions, solve, solve_loaded};
use rotorcms::system::linear::{self, FrfKind, Whirl};
use std::path::Path;

#[test]
fn default_coring_tool_has_the_dissertations_dynamics() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("substructures/coring_tool.toml");
    let cache = Path::new(env!("CARGO_MANIFEST_DIR")).join("reductions/cache");
    let opts = SystemOptions { cache_dir: cache, ..Default::default() };
    let s = solve(&file, &opts, &|_| {}).expect("default model solves");
    let m = &s.model;

    // Rigid-body motions: only connectors to ground may store energy (relative measure of order
    // one); in every part and internal connector it must be round-off. Belts between rotors of
    // different radii stretch by (r_a - r_b) theta under a rigid rotation about the axis, which
    // is physical, so they count as "to ground" here.
    let checks = linear::rigid_body_check(m, &s.sys);
    let ground = ["hand_arm", "drive", "stand_front", "stand_rear", "belt_1", "belt_2"];
    let hand: f64 = checks.iter().filter(|c| c.0 == "hand_arm").map(|c| c.2).fold(0.0, f64::max);
    assert!(hand > 0.1, "hand-arm relative energy {hand}");
    for (name, motion, e) in &checks {
        if !ground.contains(&name.as_str()) {
            assert!(*e < 1e-8, "{name} stores relative energy {e:.3e} under rigid motion {motion}");
        }
    }

    let modes = linear::rest_modes(m, &s.sys, &s.basis).expect("rest modes");
    let top_hz = m.spec.operating.speed_range_rpm[1] / 60.0;
    // The first lateral pair in which the drive shaft carries the largest strain share.
    let pair: Vec<&linear::RestMode> = modes
        .iter()
        .filter(|r| r.kind == "lateral" && r.strain_energy.first().map(|x| x.0 == "shaft").unwrap_or(false))
        .take(2)
        .collect();
    assert_eq!(pair.len(), 2, "no shaft-bending pair: {:#?}", modes.iter().map(|r| &r.description).collect::<Vec<_>>());
    let (f1, f2) = (pair[0].frequency_hz, pair[1].frequency_hz);
    // Against the rest of the machine: the housing moves too; the core bit moves most of the rotors.
    for r in &pair {
        assert!(r.kinetic_energy.iter().any(|k| k.0 == "housing" && k.1 > 0.1), "{}", r.description);
        assert!(r.kinetic_energy.iter().any(|k| k.0 == "core_bit" && k.1 > 0.1), "{}", r.description);
    }
    // Nothing elastic below it but the rigid-body modes on the hand and drive-train torsion.
    for r in modes.iter().filter(|r| r.frequency_hz < f1 - 1e-6) {
        assert!(r.kind != "lateral" || r.strain_energy.first().map(|x| x.0 == "hand_arm").unwrap_or(false), "mode below the pair: {}", r.description);
    }
    let split = (f2 - f1) / f1;
    assert!(split > 1e-3 && split < 0.1, "split of the pair {f1:.2}/{f2:.2} Hz by the hand: {split:.4}");
    // Between the sleeve's and the shaft's 1x lines inside the speed range.
    let sleeve = m.frames.iter().position(|f| f.name == "sleeve").expect("sleeve frame");
    let ratio_sleeve = m.rotor_speed(sleeve, 1.0) / m.rotor_speed(m.reference, 1.0);
    assert!(f1 < top_hz && f2 > ratio_sleeve * m.spec.operating.speed_range_rpm[0] / 60.0);
    assert!(f2 < ratio_sleeve * top_hz, "pair {f2:.1} Hz must be crossed by the sleeve's 1x ({:.1} Hz at the top speed)", ratio_sleeve * top_hz);

    // Campbell: the forward branch of the pair crosses 1x shaft first, then 1x sleeve, in range.
    let hi = m.spec.operating.speed_range_rpm[1];
    let speeds: Vec<f64> = (0..100).map(|i| 1.1 * hi * i as f64 / 99.0).collect();
    let c = linear::campbell(m, &s.basis, &speeds, None, m.spec.analysis.f_max_hz).expect("campbell");
    let near_pair = |k: &&linear::CriticalSpeed| k.whirl == Whirl::Forward && k.in_speed_range && (k.frequency_hz - f2).abs() < 0.1 * f2;
    let shaft_x = c.critical_speeds.iter().filter(near_pair).find(|k| k.order == "1x shaft").expect("1x shaft crossing of the pair");
    let sleeve_x = c.critical_speeds.iter().filter(near_pair).find(|k| k.order == "1x sleeve").expect("1x sleeve crossing of the pair");
    assert!(shaft_x.rpm < sleeve_x.rpm, "shaft 1x at {} rpm must come before sleeve 1x at {} rpm", shaft_x.rpm, sleeve_x.rpm);
    // The crossing speed is where the order meets the branch: rpm/60 = f (1x shaft).
    assert!((shaft_x.rpm / 60.0 - shaft_x.frequency_hz).abs() < 1e-9 * shaft_x.rpm);

    // Sensor rig bending about three times higher.
    let rig = modes.iter().find(|r| r.kind == "lateral" && r.kinetic_energy.first().map(|x| x.0 == "sensor_rig").unwrap_or(false)).expect("rig mode");
    let rig_ratio = rig.frequency_hz / f1;
    assert!((2.4..3.6).contains(&rig_ratio), "rig bending at {:.1} Hz = {rig_ratio:.2} x the first pair", rig.frequency_hz);
    // Second bending of the rotor well above the speed range (more than twice the top 1x).
    let second = modes
        .iter()
        .filter(|r| r.frequency_hz > f2 + 1e-6 && r.kind == "lateral")
        .find(|r| r.strain_energy.iter().take(3).any(|x| x.0.starts_with("shaft")) && r.kinetic_energy.iter().take(3).any(|x| x.0 == "core_bit" || x.0 == "chuck_inner"))
        .expect("second bending");
    assert!(second.frequency_hz > 2.0 * top_hz, "second bending {:.1} Hz vs top speed {top_hz:.1} Hz", second.frequency_hz);

    // The hand adds damping: the tip accelerance peak drops and the mode's damping ratio rises.
    let freqs: Vec<f64> = (0..800).map(|i| 0.8 * f1 + 0.4 * f1 * i as f64 / 799.0).collect();
    let h_hand = linear::frf(m, &s.basis, "tip_y", "tip_y", &freqs, 0.0, FrfKind::Accelerance).expect("frf");
    let free = SystemOptions { without: vec!["hand_arm".into()], ..opts.clone() };
    let (_, b_free, _) = solve_loaded(m, &free, &|_| {}).expect("free");
    let h_free = linear::frf(m, &b_free, "tip_y", "tip_y", &freqs, 0.0, FrfKind::Accelerance).expect("frf free");
    let peak = |h: &[faer::c64]| h.iter().map(|z| z.norm()).fold(0.0, f64::max);
    assert!(peak(&h_hand) < 0.5 * peak(&h_free), "hand-held peak {:.3e} vs free {:.3e}", peak(&h_hand), peak(&h_free));
    let zeta = |b: &linear::ModalBasis| linear::damped_mode_near(b, f1).unwrap().expect("a damped mode near the pair").1;
    assert!(zeta(&s.basis) > 2.0 * zeta(&b_free), "damping with hand {} vs without {}", zeta(&s.basis), zeta(&b_free));
}
