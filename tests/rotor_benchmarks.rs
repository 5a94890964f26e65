//! Rotor benchmarks from 3D solids against published beam-model and analytic references
//! (values copied from /work/shared/reference/README.md, section "Rotor benchmarks").
//!
//! Each flexible rotor is one generated `stepped_shaft` part, reduced by Craig-Bampton with
//! rbe3 end faces as bearing seats (the beam references put their bearings on the end nodes;
//! an rbe3 on the end face carries the mean motion of that section, which is what a beam node
//! is), placed in a spinning frame and put on `law = "linear"` bearings, axially held at one
//! end only; frequencies come from `linear::campbell`. Three builds per disk rotor:
//! - solid disks as separate annulus parts (the acceptance build): each disk's bore is one
//!   rbe2 hub, tied at one point to an rbe3 ring of a plain solid shaft at the disk centre, as
//!   a beam model joins a disk at one node; elastic disks with their true inertia that do not
//!   stiffen the shaft: within 2 % of the references;
//! - "bonded disks": the disks as full-radius segments of the shaft solid, a physically
//!   different rotor: the disks stiffen the shaft over their thickness, so these run 1-4 %
//!   above the beams (one-sided band, see each test);
//! - the references' rigid disks (rigid bodies) on the solid shaft: these must match the beams
//!   closely, which shows that the offset of the bonded build is the disks' stiffening.
//! Plus SDLL141A (plain shaft, analytic Timoshenko) and an analytic rigid rotor that checks the
//! rigid-body gyroscopic terms alone. Reductions are cached under CARGO_TARGET_TMPDIR, so only
//! the first run pays for them.

use rotorcms::system::linear::{self, Campbell, Whirl};
use rotorcms::system::SystemModel;
use std::f64::consts::{PI, TAU};
use std::path::PathBuf;

fn data(rotor: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/rotors").join(rotor).join("system.toml")
}

/// One cache per rotor (tests run in parallel threads).
fn cache(rotor: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("rotor_benchmarks").join(rotor)
}

fn load(rotor: &str) -> SystemModel {
    let c = cache(rotor);
    std::fs::create_dir_all(&c).expect("cache dir");
    SystemModel::load(&data(rotor), &c, None, &|_| {}).unwrap_or_else(|e| panic!("{rotor}: {e:#}"))
}

/// Campbell diagram at `rpm` with the file's analysis settings, and the frequencies (Hz) of
/// the modes at rest that are not lateral (axial, torsional, rigid).
fn campbell(m: &SystemModel, rpm: &[f64]) -> (Campbell, Vec<f64>) {
    let sys = linear::assemble(m, m.spec.analysis.stress_stiffening, &[]).expect("assemble");
    let basis = linear::modal_basis(&sys, m.spec.analysis.modes, m.spec.analysis.full_limit).expect("modal basis");
    let rest = linear::rest_modes(m, &sys, &basis).expect("rest modes");
    let other: Vec<f64> = rest.iter().filter(|r| r.kind != "lateral").map(|r| r.frequency_hz).collect();
    (linear::campbell(m, &basis, rpm, None, m.spec.analysis.f_max_hz).expect("campbell"), other)
}

/// The `n` lowest lateral branches (by frequency at the first speed, which must be rest):
/// branches that start at a non-lateral rest mode (axial and torsional modes do not change
/// with speed, and carry no bearing damping) are left out, as are rigid-body modes.
fn lowest_branches<'a>(c: &'a Campbell, other: &[f64], n: usize) -> Vec<&'a linear::CampbellMode> {
    assert_eq!(c.speeds_rpm[0], 0.0);
    let lateral = |f: f64| f > 1.0 && !other.iter().any(|&o| (f - o).abs() <= 1e-6 * o.abs().max(1.0));
    let mut b: Vec<&linear::CampbellMode> = c.modes.iter().filter(|b| lateral(b.frequencies_hz[0])).collect();
    b.sort_by(|x, y| x.frequencies_hz[0].total_cmp(&y.frequencies_hz[0]));
    assert!(b.len() >= n, "only {} elastic branches below f_max", b.len());
    b.truncate(n);
    b
}

/// Frequencies of `branches` at speed index `k`, sorted.
fn sorted_at(branches: &[&linear::CampbellMode], k: usize) -> Vec<f64> {
    let mut f: Vec<f64> = branches.iter().map(|b| b.frequencies_hz[k]).collect();
    assert!(f.iter().all(|x| x.is_finite()), "a branch was lost at speed index {k}: {f:?}");
    f.sort_by(f64::total_cmp);
    f
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b) / b
}

/// Compare and report; returns the largest |relative error|.
fn compare(label: &str, got: &[f64], want: &[f64], tol: f64) -> f64 {
    compare_band(label, got, want, (-tol, tol))
}

/// Compare and report: every relative error (got - want) / want must lie in `band`; returns
/// the largest |relative error|.
fn compare_band(label: &str, got: &[f64], want: &[f64], band: (f64, f64)) -> f64 {
    assert_eq!(got.len(), want.len());
    let mut worst: f64 = 0.0;
    for (g, w) in got.iter().zip(want) {
        let e = rel(*g, *w);
        println!("{label}: {g:10.4} vs {w:10.4}  {:+.3} %", 100.0 * e);
        assert!(e >= band.0 && e <= band.1, "{label}: {g} vs {w}: error {:+.3} % outside [{:+.1} %, {:+.1} %]", 100.0 * e, 100.0 * band.0, 100.0 * band.1);
        worst = worst.max(e.abs());
    }
    worst
}

/// Mass (kg) of the elements of set `set` whose centroid lies outside radius `r_in` (part
/// coordinates, axis z): the disk annulus without the shaft running through it.
fn annulus_mass(m: &SystemModel, set: &str, r_in: f64) -> f64 {
    let mesh = &m.parts[0].mesh;
    let els = mesh.element_sets.get(set).unwrap_or_else(|| panic!("element set {set}"));
    let mut mass = 0.0;
    for &e in els {
        let el = &mesh.elements[e];
        let x: Vec<[f64; 3]> = el.nodes.iter().map(|&n| mesh.coords[n]).collect();
        let c = x.iter().fold([0.0; 2], |a, p| [a[0] + p[0], a[1] + p[1]]);
        let r = (c[0] / x.len() as f64).hypot(c[1] / x.len() as f64);
        if r > r_in {
            let v = rotorcms::fe::element::element_volume(el.kind, &x).expect("volume");
            mass += v * mesh.materials[el.material].density;
        }
    }
    mass
}

/// SDLL124A reference (Hz) at 0, 10000, 20000, 30000 rpm: the four lowest whirl frequencies.
const SDLL124A_RPM: [f64; 4] = [0.0, 10000.0, 20000.0, 30000.0];
const SDLL124A_HZ: [[f64; 4]; 4] = [
    [60.6148, 63.026, 169.49, 185.563],
    [59.121, 64.349, 166.958, 187.522],
    [56.705, 66.265, 161.277, 191.501],
    [54.112, 68.122, 154.65, 196.0],
];

/// Four lowest lateral branches of an SDLL124A model against the reference, and their whirl
/// at 30000 rpm; returns the worst relative error.
fn sdll124a_campbell(m: &SystemModel, band: (f64, f64)) -> f64 {
    let (c, other) = campbell(m, &SDLL124A_RPM);
    let b = lowest_branches(&c, &other, 4);
    let mut worst: f64 = 0.0;
    for (k, want) in SDLL124A_HZ.iter().enumerate() {
        worst = worst.max(compare_band(&format!("{} {:5} rpm", m.name, SDLL124A_RPM[k]), &sorted_at(&b, k), want, band));
    }
    // Gyroscopic splitting: at 30000 rpm the branches whirl backward, forward, backward, forward.
    let mut at_top: Vec<(f64, Whirl)> = b.iter().map(|x| (x.frequencies_hz[3], x.whirl[3])).collect();
    at_top.sort_by(|x, y| x.0.total_cmp(&y.0));
    let whirls: Vec<Whirl> = at_top.iter().map(|x| x.1).collect();
    assert_eq!(whirls, [Whirl::Backward, Whirl::Forward, Whirl::Backward, Whirl::Forward], "{at_top:?}");
    worst
}

/// Lalanne & Ferraris 3-disk rotor, Code_Aster SDLL124A, "bonded disks" variant: the disks
/// as full-radius segments of the shaft solid (a physically different rotor from the beam's:
/// the disks stiffen the shaft; see [`sdll124a_solid_disk_parts`] for the acceptance build).
/// Reference (Hz): 0 rpm 60.6148, 63.026, 169.49, 185.563; 30000 rpm 54.112, 68.122,
/// 154.65, 196.0 (published); 10000 rpm 59.121, 64.349, 166.958, 187.522 and 20000 rpm 56.705,
/// 66.265, 161.277, 191.501 (Timoshenko beam). Disks: m = 14.58013, 45.94579, 55.13495 kg.
///
/// Tolerance: the 2 % first aimed at is NOT met, for a physical reason. The solid runs
/// +1.0 % .. +3.1 % above the beam (worst: 4th mode at rest, +3.09 %), because the solid
/// disks make the shaft rigid over their thickness (0.16 m of 1.3 m) where the beam keeps it
/// slender. `sdll124a_rigid_disks_on_solid_shaft` puts the reference's rigid disks on the same
/// solid shaft and matches to 0.02 % at rest, so shaft, bearings and gyroscopics are right and
/// the offset is the disk stiffening. Hence a one-sided band: every frequency must be above
/// the beam's (stiffening, never softening) and by at most 3.5 % (measured worst + 0.4 %).
///
/// Mesh convergence (16 around, radial 0.025 m, axial 0.05 m, fcut 3000 Hz; 5.8 s cold)
/// against 24 around, radial 0.0125 m, axial 0.025 m (65 s cold), at rest:
/// 62.274 / 64.902 / 173.685 / 191.305 Hz vs 62.117 / 64.724 / 173.301 / 190.776 Hz
/// (-0.25 / -0.27 / -0.22 / -0.28 %): the converged offset is +2.5 .. +2.8 % at rest.
#[test]
fn sdll124a_lalanne_ferraris_three_disks() {
    let t0 = std::time::Instant::now();
    let m = load("sdll124a");
    // Disk masses from the mesh: the annulus r > 0.05 m of each disk segment (the reference's
    // disks have inner radius 0.05 m, the shaft continuing through them). The 16-sided
    // mesh with quadratic (curved) edges is exact up to the chordal error of the arcs.
    for (set, want) in [("DISK_1", 14.58013), ("DISK_2", 45.94579), ("DISK_3", 55.13495)] {
        let got = annulus_mass(&m, set, 0.05);
        println!("{set}: mass {got:.4} kg vs {want} kg ({:+.3} %)", 100.0 * rel(got, want));
        assert!(rel(got, want).abs() < 0.005, "{set}: mass {got} kg vs {want} kg");
    }
    let worst = sdll124a_campbell(&m, (0.0, 0.035));
    println!("SDLL124A worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}

/// Friswell Ex. 5.9.1 reference (rad/s) at 0 and 4000 rpm: the six lowest lateral modes.
const FRISWELL_RPM: [f64; 2] = [0.0, 4000.0];
const FRISWELL_RAD_S: [[f64; 6]; 2] = [[86.66, 86.66, 274.31, 274.31, 716.79, 716.79], [85.39, 87.80, 251.78, 294.71, 600.18, 827.08]];

/// Six lowest lateral branches of a Friswell 5.9.1 model against the reference; returns the
/// worst relative error.
fn friswell_campbell(m: &SystemModel, band: (f64, f64)) -> f64 {
    friswell_campbell_whirl(m, band, false)
}

/// [`friswell_campbell`], and with `whirl` the whirl directions at 4000 rpm: by frequency
/// backward, forward for each of the three pairs.
fn friswell_campbell_whirl(m: &SystemModel, band: (f64, f64), whirl: bool) -> f64 {
    let (c, other) = campbell(m, &FRISWELL_RPM);
    let b = lowest_branches(&c, &other, 6);
    let mut worst: f64 = 0.0;
    for (k, want) in FRISWELL_RAD_S.iter().enumerate() {
        let got: Vec<f64> = sorted_at(&b, k).iter().map(|f| f * TAU).collect();
        worst = worst.max(compare_band(&format!("{} {:5} rpm (rad/s)", m.name, FRISWELL_RPM[k]), &got, want, band));
    }
    let top = FRISWELL_RPM.len() - 1;
    if whirl {
        let mut at_top: Vec<(f64, Whirl)> = b.iter().map(|x| (x.frequencies_hz[top], x.whirl[top])).collect();
        at_top.sort_by(|x, y| x.0.total_cmp(&y.0));
        let whirls: Vec<Whirl> = at_top.iter().map(|x| x.1).collect();
        assert_eq!(whirls, [Whirl::Backward, Whirl::Forward].repeat(3), "{at_top:?}");
    }
    worst
}

/// Friswell, Penny, Garvey & Lees, Dynamics of Rotating Machines (2010), Example 5.9.1,
/// "bonded disks" variant: the disks as full-radius segments of the shaft solid (they stiffen
/// the shaft; see [`friswell_591_solid_disk_parts`] for the acceptance build). Reference (rad/s): 0 rpm 86.66 (x2), 274.31 (x2), 716.79 (x2);
/// 4000 rpm 85.39, 87.80, 251.78, 294.71, 600.18, 827.08.
///
/// Tolerance: as for SDLL124A, the 2 % first aimed at is NOT met: the solid runs +2.65 % ..
/// +4.01 % above the beam (worst: first backward mode at 4000 rpm), the local stiffening by
/// 70 mm thick disks on a 50 mm shaft. `friswell_591_rigid_disks_on_solid_shaft` (rigid
/// annular disks on the same solid shaft) matches to 0.25 %, so the offset is the disks'.
/// One-sided band: above the beam, by at most 4.5 % (measured worst + 0.5 %).
///
/// Mesh convergence (16 around, radial 0.0125 m, axial 0.05 m, fcut 2000 Hz; 7.7 s cold)
/// against 24 around, radial 0.00625 m, axial 0.025 m (97 s cold), at rest:
/// 89.990 / 282.756 / 736.547 rad/s vs 89.813 / 282.33 / 735.37 rad/s (-0.20 / -0.15 /
/// -0.16 %): the converged offset is +2.6 .. +3.6 % at rest.
#[test]
fn friswell_591_two_disks() {
    let t0 = std::time::Instant::now();
    let m = load("friswell_591");
    let worst = friswell_campbell(&m, (0.0, 0.045));
    println!("Friswell worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}

/// Code_Aster SDLL141A (analytic Timoshenko, nu = 0.3): simply supported spinning shaft.
/// Reference (Hz): at rest 122.291, 483.840, 1069.722; at Omega = 1e4 rad/s backward/forward
/// 119.336/125.318, 472.449/495.481, 1045.566/1094.329.
///
/// Tolerance 1 %: the reference is the exact Timoshenko solution and the solid is a slender
/// (L/d = 18) uniform shaft, so only discretization and the pin model (rbe3 end faces)
/// separate them.
#[test]
fn sdll141a_spinning_shaft_whirl() {
    let t0 = std::time::Instant::now();
    let m = load("sdll141a");
    let omega_top = 1e4;
    let rpm: Vec<f64> = [0.0, 0.25, 0.5, 0.75, 1.0].iter().map(|s| s * omega_top * 60.0 / TAU).collect();
    let (c, other) = campbell(&m, &rpm);
    let b = lowest_branches(&c, &other, 6);
    let at_rest = [122.291, 483.840, 1069.722];
    let at_speed = [(119.336, 125.318), (472.449, 495.481), (1045.566, 1094.329)];
    let top = rpm.len() - 1;
    let mut worst: f64 = 0.0;
    for (p, pair) in b.chunks(2).enumerate() {
        let rest: Vec<f64> = pair.iter().map(|x| x.frequencies_hz[0]).collect();
        worst = worst.max(compare(&format!("SDLL141A rest pair {}", p + 1), &rest, &[at_rest[p]; 2], 0.01));
        let (bw, fw) = if pair[0].frequencies_hz[top] < pair[1].frequencies_hz[top] { (pair[0], pair[1]) } else { (pair[1], pair[0]) };
        worst = worst.max(compare(&format!("SDLL141A pair {} at 1e4 rad/s (B, F)", p + 1), &[bw.frequencies_hz[top], fw.frequencies_hz[top]], &[at_speed[p].0, at_speed[p].1], 0.01));
        for k in 1..rpm.len() {
            assert_eq!(bw.whirl[k], Whirl::Backward, "pair {}: lower branch at {:.0} rpm whirls {:?}", p + 1, rpm[k], bw.whirl[k]);
            assert_eq!(fw.whirl[k], Whirl::Forward, "pair {}: upper branch at {:.0} rpm whirls {:?}", p + 1, rpm[k], fw.whirl[k]);
            assert!(bw.frequencies_hz[k] < bw.frequencies_hz[k - 1], "pair {}: backward branch does not decrease: {:?}", p + 1, bw.frequencies_hz);
            assert!(fw.frequencies_hz[k] > fw.frequencies_hz[k - 1], "pair {}: forward branch does not increase: {:?}", p + 1, fw.frequencies_hz);
        }
    }
    println!("SDLL141A worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}

/// Rigid rotor on two isotropic supports k at z = +-a from the centre of mass (README,
/// "Rotor benchmarks"): cylindrical w = sqrt(2k/m), conical from
/// J_t w^2 -+ J_p Omega w - 2 k a^2 = 0, axial sqrt(k_z/m); the spin (torsion) mode is free.
/// The whole spectrum (5 non-zero modes) is compared at each speed.
///
/// Tolerance 0.5 %: the model is exact (6 DOFs, no discretization); anything beyond round-off
/// is a wrong gyroscopic term or connector placement.
#[test]
fn rigid_rotor_gyroscopics_analytic() {
    let m = load("rigid_rotor");
    let (mass, jt, jp, k, a, kz): (f64, f64, f64, f64, f64, f64) = (10.0, 0.05, 0.08, 1e6, 0.1, 9e6);
    let rpm = [0.0, 3000.0, 10000.0];
    // The whole spectrum, axial mode included.
    let (c, _) = campbell(&m, &rpm);
    let b = lowest_branches(&c, &[], 5);
    assert_eq!(c.modes.iter().filter(|x| x.frequencies_hz[0] > 1.0).count(), 5, "a rigid rotor on springs has 5 elastic modes");
    for (i, &n) in rpm.iter().enumerate() {
        let om = n * TAU / 60.0;
        let cyl = (2.0 * k / mass).sqrt();
        let disc = ((jp * om).powi(2) + 8.0 * jt * k * a * a).sqrt();
        let (backward, forward) = ((-jp * om + disc) / (2.0 * jt), (jp * om + disc) / (2.0 * jt));
        let mut want: Vec<f64> = [cyl, cyl, backward, forward, (kz / mass).sqrt()].iter().map(|w| w / (2.0 * PI)).collect();
        want.sort_by(f64::total_cmp);
        compare(&format!("rigid rotor {n:5} rpm"), &sorted_at(&b, i), &want, 0.005);
    }
}

/// SDLL124A with the reference's own rigid disks (README masses and inertias) on the solid
/// shaft, joined to node rings at the disk centres: the same reference values as
/// [`sdll124a_lalanne_ferraris_three_disks`]. This separates the shaft/bearing/gyroscopic
/// modelling (which should match the beam closely) from the stiffening by solid disks.
///
/// Tolerance 1 %: measured +0.02 % at rest and within 0.15 % against the Timoshenko values at
/// 10000 and 20000 rpm; the published 30000 rpm values (from the original, coarser beam model)
/// are met to -0.55 % (3rd mode). Joints: stiff linear connectors (1e11 N/m, 1e10 N m/rad),
/// not `law = "tie"`, whose rotational penalty (stiffness x 1e-4 = 1e6 N m/rad) would be
/// softer than the shaft's bending stiffness EI/L ~ 3e6 N m/rad.
#[test]
fn sdll124a_rigid_disks_on_solid_shaft() {
    let t0 = std::time::Instant::now();
    let m = load("sdll124a_rigid_disks");
    let worst = sdll124a_campbell(&m, (-0.01, 0.01));
    println!("SDLL124A rigid disks worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}

/// Friswell Ex. 5.9.1 with rigid disks (annuli on the shaft, properties in the system file) on
/// the solid shaft: the same reference values as [`friswell_591_two_disks`].
///
/// Tolerance 0.5 %: measured worst -0.24 % (600.18 rad/s at 4000 rpm), all others within
/// 0.1 %; the reference is itself a beam FE model with few elements. The disk data (annuli
/// with the shaft's diameter as bore, Id with the thickness term) reproduce 86.66 rad/s to
/// 1e-5, which identifies them as the book's.
#[test]
fn friswell_591_rigid_disks_on_solid_shaft() {
    let t0 = std::time::Instant::now();
    let m = load("friswell_591_rigid_disks");
    let worst = friswell_campbell(&m, (-0.005, 0.005));
    println!("Friswell rigid disks worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}

/// Mesh mass (kg) of the whole part `name`.
fn part_mass(m: &SystemModel, name: &str) -> f64 {
    let p = m.parts.iter().find(|p| p.name == name).unwrap_or_else(|| panic!("part {name}"));
    let mesh = &p.mesh;
    let mut mass = 0.0;
    for el in &mesh.elements {
        let x: Vec<[f64; 3]> = el.nodes.iter().map(|&n| mesh.coords[n]).collect();
        mass += rotorcms::fe::element::element_volume(el.kind, &x).expect("volume") * mesh.materials[el.material].density;
    }
    mass
}

/// Check the mesh mass of each disk part against the reference (0.5 %: the 16-sided mesh
/// with quadratic, curved edges is exact up to the chordal error of the arcs).
fn check_disk_masses(m: &SystemModel, want: &[(&str, f64)]) {
    for &(name, w) in want {
        let got = part_mass(m, name);
        println!("{name}: mass {got:.4} kg vs {w} kg ({:+.3} %)", 100.0 * rel(got, w));
        assert!(rel(got, w).abs() < 0.005, "{name}: mass {got} kg vs {w} kg");
    }
}

/// SDLL124A with the disks as separate solid annulus parts (the acceptance build): a plain
/// solid shaft, and each disk an elastic annulus (bore 0.1 m) tied at one point, as in the
/// beam model: a `tie` joins the rbe3 on the disk's bore ring at mid-thickness to the rbe3 on
/// the shaft's outer ring at the disk centre. The disks carry their true solid inertia but do
/// not stiffen the shaft. Same reference values as [`sdll124a_lalanne_ferraris_three_disks`].
///
/// Tolerance 2 % on all four frequencies at all four speeds: what still separates the model
/// from the reference is the disks' own elasticity (the beam's disks are rigid) and the 3D
/// solid shaft against a Timoshenko beam (shear, Poisson effects, the rbe3 seats of bearings
/// and disks, discretization). Measured: within 0.012 % at rest, worst -1.90 % (3rd mode,
/// backward, at 30000 rpm; -0.78 % at 20000 rpm). The rigid-disk build on the same shaft gives
/// -0.55 % there, so -1.35 % is the disks dishing under the gyroscopic moment, and it is
/// converged: disks at 32 around x 12 radial x 4 axial give -1.93 %; disk fcut 10 kHz -1.92 %;
/// ties 10x stiffer change every frequency by < 0.02 %. The hub matters: a single bore ring at
/// mid-thickness lets the disk rock about that line (-10 % at 30000 rpm as rbe3 or rbe2), an
/// rbe3 on the whole bore -5.6 %; the rbe2 bore hub is the beam model's rigid disk-to-node joint.
#[test]
fn sdll124a_solid_disk_parts() {
    let t0 = std::time::Instant::now();
    let m = load("sdll124a_solid_disks");
    check_disk_masses(&m, &[("disk_1", 14.58013), ("disk_2", 45.94579), ("disk_3", 55.13495)]);
    let worst = sdll124a_campbell(&m, (-0.02, 0.02));
    println!("SDLL124A solid disk parts worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}

/// Friswell Ex. 5.9.1 with the disks as separate solid annulus parts, joined to a plain solid
/// shaft as in [`sdll124a_solid_disk_parts`]: the acceptance build. Same reference values as
/// [`friswell_591_two_disks`], and the whirl directions at 4000 rpm.
///
/// Tolerance 2 % on the six lowest lateral frequencies at 0 and 4000 rpm: what separates
/// the model from the reference is the disks' own elasticity (the book's disks are rigid)
/// and the 3D solid shaft against a Timoshenko beam with few elements. Measured: within
/// 0.16 % at rest, worst -0.46 % (600.18 rad/s at 4000 rpm; rigid disks: -0.24 %); disks at
/// 32 x 10..12 x 4 elements give -0.47 %. Bearing A carries a torsional spring (see the
/// system file) because with the spin mode free the first backward branch is lost at speed.
#[test]
fn friswell_591_solid_disk_parts() {
    let t0 = std::time::Instant::now();
    let m = load("friswell_591_solid_disks");
    check_disk_masses(&m, &[("disk_1", 32.589728), ("disk_2", 51.525261)]);
    let worst = friswell_campbell_whirl(&m, (-0.02, 0.02), true);
    println!("Friswell solid disk parts worst {:.3} %, {:.1} s", 100.0 * worst, t0.elapsed().as_secs_f64());
}
