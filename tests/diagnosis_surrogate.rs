//! The reduced-basis surrogate of the part-level diagnosis against exact full-FE solves.
//!
//! Independent reference: `gap::evaluate_modes` on the mesh `PartContext::build` makes (full
//! assembly, sparse shift-invert Lanczos), for every part-level effect at points across the
//! benchmark's draws and the priors' edges. The surrogate (nominal modes up to about 3x the
//! evaluated ones, projected element groups) must give every paired frequency within the
//! stated tolerance and the same mode types. The tolerance is what the corrected-surrogate
//! loop needs, not the reported accuracy: the fits offset the surrogate by the exact value at
//! the current point, and every reported number is exact.

use rotorcms::diagnosis::bench::BENCH_PART;
use rotorcms::diagnosis::gap::{evaluate_modes, pair_with};
use rotorcms::diagnosis::surrogate::Surrogate;
use rotorcms::diagnosis::{EffectKind, PartContext};
use rotorcms::mesh::generators::parse_part_toml;
use rotorcms::updating::pairing::Target;

#[test]
fn surrogate_frequencies_match_exact_solves_over_the_priors() {
    let def = parse_part_toml(BENCH_PART, std::path::Path::new("bench_part.toml")).unwrap();
    let ctx = PartContext::new(&def).unwrap();
    let mesh = ctx.build(&[], &[]).unwrap();
    let n_modes = 24;
    // The defaults of `DiagnoseOptions`: 2 basis modes per evaluated mode, 180 enrichment vectors.
    let sur = Surrogate::build(&ctx, &mesh, 2 * n_modes, n_modes, 180).unwrap();
    eprintln!("basis {} ({} groups), built in {:.2} s", sur.r, sur.group_count(), sur.build_s);
    assert!(!sur.supports(&[EffectKind::OuterDiameter]));
    let nominal = evaluate_modes(&mesh, n_modes).unwrap();
    // Targets: the nominal's typed modes up to about 10.5 kHz (the FRF bench's band).
    let targets: Vec<Target> = nominal
        .modes
        .iter()
        .filter(|m| m.kind != "other" && m.frequency_hz < 10_500.0)
        .enumerate()
        .map(|(i, m)| Target { measured: i, frequency_hz: m.frequency_hz, kind: Some(m.kind.clone()), order: m.order })
        .collect();
    assert!(targets.len() >= 8, "{} targets", targets.len());
    let (l, z0, mk) = (ctx.length(), ctx.z_min, ctx.mass_kg);
    let cases: Vec<(EffectKind, Vec<f64>, f64)> = vec![
        // Measured (2026-12-22): 6.8e-8, 1.9e-6, 3.5e-7, 7.3e-5, 1.3e-5, 4.5e-4, 8.8e-5, 1.0e-2.
        // E scales the steel only, so the shapes change (the aluminium end keeps its E).
        (EffectKind::YoungsModulus, vec![0.94], 1e-5),
        (EffectKind::YoungsModulus, vec![1.3], 1e-5),
        (EffectKind::Density, vec![1.06], 1e-5),
        (EffectKind::AddedMass, vec![0.06 * mk, z0 + 0.23 * l], 5e-4),
        (EffectKind::AddedMass, vec![0.03 * mk, z0 + 0.81 * l], 5e-4),
        // The bench draws depths 0.3-0.7; 0.9 is the prior's edge (a 10x softer band).
        (EffectKind::LocalStiffnessLoss, vec![0.7, z0 + 0.37 * l], 2e-3),
        (EffectKind::LocalStiffnessLoss, vec![0.4, z0 + 0.66 * l], 2e-3),
        (EffectKind::LocalStiffnessLoss, vec![0.9, z0 + 0.52 * l], 3e-2),
    ];
    for (e, v, tol) in cases {
        let ex = evaluate_modes(&ctx.build(&[e], &[v.clone()]).unwrap(), n_modes).unwrap();
        let t = std::time::Instant::now();
        let se = sur.eval(&[e], &[v.clone()]).unwrap();
        let ts = t.elapsed().as_secs_f64();
        let ie = pair_with(&targets, &ex).unwrap();
        let is = pair_with(&targets, &se).expect("the surrogate's types pair like the exact ones");
        let mut worst = 0.0f64;
        for (&a, &b) in ie.iter().zip(&is) {
            let rel = (se.modes[b].frequency_hz - ex.modes[a].frequency_hz) / ex.modes[a].frequency_hz;
            worst = worst.max(rel.abs());
            // Rayleigh-Ritz: the surrogate's frequency is an upper bound of the exact one
            // (up to round-off and the interpolation in the outer diameter).
            assert!(rel > -1e-9, "{e:?} {v:?}: surrogate below exact by {rel}");
        }
        let dm = (se.mass_kg - ex.mass_kg).abs() / ex.mass_kg;
        eprintln!("{e:?} {v:?}: worst relative frequency error {worst:.2e}, mass {dm:.1e} ({:.1} ms)", 1e3 * ts);
        assert!(worst < tol, "{e:?} {v:?}: surrogate off by {worst} (tolerance {tol})");
        assert!(dm < 1e-9, "{e:?}: mass off by {dm}");
    }
}
