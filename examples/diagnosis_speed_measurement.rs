//! Measurement for the diagnosis speed benchmark (`benches/diagnosis_speed/run.sh`): the
//! benchmark part of `diagnose-bench` at a finer refinement (the diagnosed model), a truth one
//! refinement finer with a hidden ring mass, and accelerance FRFs at 20 triaxial points
//! (4 stations x 5 around: wave numbers 0..2 resolved) for 3 references (tangential at the
//! connecting end, X on the tube, axial near the free end): 60 point-reference FRFs (180
//! scalar ones), 0.5 % complex noise, 1 % calibration gains, modal damping 0.05-0.5 %, band
//! 0.7 f1 .. midway between the 9th and 10th typed truth modes, 1.25 Hz lines.
//!
//! Usage: `diagnosis_speed_measurement OUT_DIR [REFINEMENT]` writes `OUT_DIR/part.toml` (the
//! diagnosed part) and `OUT_DIR/frf.uff` (UFF 15 nodes + 58 FRFs).

use num_complex::Complex64;
use rotorcms::diagnosis::bench::{BENCH_PART, Rng};
use rotorcms::diagnosis::gap::evaluate;
use rotorcms::diagnosis::{EffectKind, PartContext};
use rotorcms::ema::identify::FrfKind;
use rotorcms::ema::synth::{Measurement, synthesize};
use rotorcms::ema::uff::{Dataset, Function58, Node, Nodes, write_uff};
use rotorcms::mesh::generators::parse_part_toml;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(args.get(1).map(String::as_str).unwrap_or("benches/diagnosis_speed/out"));
    let refinement: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    std::fs::create_dir_all(&out)?;
    let text = BENCH_PART.replace("axial_element_size = 0.02\n", &format!("axial_element_size = 0.02\nrefinement = {refinement}\n"));
    let def = parse_part_toml(&text, std::path::Path::new("part.toml"))?;
    std::fs::write(out.join("part.toml"), &text)?;
    let mut tdef = def.clone();
    tdef.refinement = refinement + 1;
    let nominal = PartContext::new(&def)?;
    let mut truth = PartContext::new(&tdef)?;
    truth.axial_element = nominal.axial_element;
    let (mass, z) = (0.04 * nominal.mass_kg, nominal.z_min + 0.3 * nominal.length());
    let tmesh = truth.build(&[EffectKind::AddedMass], &[vec![mass, z]])?;
    eprintln!("diagnosed part: refinement {refinement}, {} DOF; truth: {} DOF, ring mass {mass:.5} kg at z = {z:.4} m", nominal.build(&[], &[])?.dof_count(), tmesh.dof_count());
    let tev = evaluate(&tmesh, 20_000.0, true)?;
    let typed: Vec<f64> = tev.modes.iter().filter(|m| m.kind != "other").map(|m| m.frequency_hz).collect();
    let band = (0.7 * typed[0], 0.5 * (typed[8] + typed[9]));
    // Sensors: outer-surface nodes nearest 4 stations x 5 points around.
    let rmax = tmesh.coords.iter().map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt()).fold(0.0, f64::max);
    let (stations, around) = (4usize, 5usize);
    let mut nodes = Vec::new();
    for s in 0..stations {
        let zs = truth.z_min + truth.length() * (s as f64 + 0.5) / stations as f64;
        for a in 0..around {
            let th = std::f64::consts::TAU * a as f64 / around as f64;
            let t = [2.0 * rmax * th.cos(), 2.0 * rmax * th.sin(), zs];
            let d = |p: &[f64; 3]| (0..3).map(|k| (p[k] - t[k]).powi(2)).sum::<f64>();
            nodes.push((0..tmesh.coords.len()).min_by(|&i, &j| d(&tmesh.coords[i]).total_cmp(&d(&tmesh.coords[j]))).unwrap());
        }
    }
    let mut outputs = Vec::new();
    let mut out_index = Vec::new();
    for (k, &n) in nodes.iter().enumerate() {
        for d in 1..=3 {
            outputs.push(((k + 1) as i64, d as i64));
            out_index.push(3 * n + d - 1);
        }
    }
    let refs: [(usize, i64); 3] = [(0, 2), (2 * around, 1), (3 * around, 3)];
    let inputs: Vec<(i64, i64)> = refs.iter().map(|&(p, d)| ((p + 1) as i64, d)).collect();
    let in_index: Vec<usize> = refs.iter().map(|&(p, d)| 3 * nodes[p] + d as usize - 1).collect();
    let mut rng = Rng::new(11);
    let model = rotorcms::diagnosis::bench::truth_modal_model(&tev, &out_index, &in_index, (0.0005, 0.005), &mut rng);
    let df = 1.25;
    let nl = ((band.1 - band.0) / df).floor() as usize + 1;
    let node_coords: Vec<(u64, [f64; 3])> = nodes.iter().enumerate().map(|(k, &n)| ((k + 1) as u64, tmesh.coords[n])).collect();
    let meas = Measurement { freq_hz: (0..nl).map(|k| band.0 + k as f64 * df).collect(), outputs: outputs.clone(), inputs: inputs.clone(), kind: FrfKind::Accelerance, noise: 0.005, calibration_sd: 0.01, node_coords: node_coords.clone() };
    let (set, _) = synthesize(&model, &meas, &mut || rng.normal())?;
    let mut ds = vec![Dataset::Nodes(Nodes { format: 15, nodes: node_coords.iter().map(|n| Node { id: n.0, def_cs: 1, disp_cs: 1, color: 1, xyz: n.1 }).collect() })];
    for (o, &(node, dir)) in set.outputs.iter().enumerate() {
        for (i, &(rn, rd)) in set.inputs.iter().enumerate() {
            let data: Vec<Complex64> = set.h[o][i].clone();
            let mut f = Function58::new_even(band.0, df, data, true);
            f.rsp_node = node;
            f.rsp_dir = dir;
            f.ref_node = rn;
            f.ref_dir = rd;
            // Ordinate: acceleration (12) over force.
            f.axes[1].data_type = 12;
            ds.push(Dataset::Function58(f));
        }
    }
    write_uff(&out.join("frf.uff"), &ds, true)?;
    eprintln!("{} points x {} references = {} point-reference FRFs ({} scalar), {nl} lines {:.0}..{:.0} Hz; truth modes in band: {}", nodes.len(), inputs.len(), nodes.len() * inputs.len(), set.outputs.len() * set.inputs.len(), band.0, band.1, tev.modes.iter().filter(|m| m.frequency_hz >= band.0 && m.frequency_hz <= band.1).count());
    Ok(())
}
