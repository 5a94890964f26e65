//! Synthetic "measured" modes of a system file with some fields changed:
//! `cargo run --release --example system_measurement -- SYSTEM.toml OUT SENSORS MODES PATH=VALUE|PATH*=FACTOR ...`
//! (SENSORS comma-separated sensor names, MODES comma-separated 1-based mode indices). The
//! perturbed model is solved like `rotorcms modes`; frequencies, damping ratios and shapes at
//! the sensors are written as a measured-modes TOML for `rotorcms update` (OUT.toml), or, when
//! OUT ends in `.uff`, as UFF datasets 15 + 55: one node per distinct position of the named
//! absolute sensors (labels 1, 2, .. in SENSORS order, coordinates in m, shifted by
//! `ROTORCMS_NODE_OFFSET_MM` along +x, +y, +z each, default 0) with x, y, z per node, for
//! the mapping of measured DOFs to sensors by position.
use rotorcms::ema::uff::{Dataset, Mode55, Node, Nodes, write_uff};
use rotorcms::study::ParamValue;
use rotorcms::study::apply::{apply, parse_path};
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(a.len() >= 4, "usage: SYSTEM.toml OUT.toml|OUT.uff SENSORS MODES [PATH=VALUE|PATH*=FACTOR ...]");
    let system = Path::new(&a[0]);
    let cache = Path::new("reductions/cache");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(system)?)?;
    for e in &a[4..] {
        let (p, v, scale) = match e.split_once("*=") {
            Some((p, v)) => (p, v, true),
            None => {
                let (p, v) = e.split_once('=').ok_or_else(|| anyhow::anyhow!("'{e}': expected PATH=VALUE or PATH*=FACTOR"))?;
                (p, v, false)
            }
        };
        let fp = parse_path(p).map_err(|m| anyhow::anyhow!("{p}: {m}"))?;
        apply(&mut t, &fp, &ParamValue::Num(v.parse()?), scale).map_err(|m| anyhow::anyhow!("{p}: {m}"))?;
    }
    let sensors: Vec<String> = a[2].split(',').map(str::to_string).collect();
    let which: Vec<usize> = a[3].split(',').map(|s| s.trim().parse::<usize>().map(|i| i - 1)).collect::<Result<_, _>>()?;
    let out = Path::new(&a[1]);
    if !out.extension().is_some_and(|e| e.eq_ignore_ascii_case("uff") || e.eq_ignore_ascii_case("unv")) {
        let text = rotorcms::updating::system::synthetic_measurement(&toml::to_string(&t)?, system, cache, &sensors, &which, None)?;
        let head = format!("# synthetic measurement: {} with {}\n", a[0], a[4..].join(" "));
        rotorcms::atomic_write::write_atomic(out, (head + &text).as_bytes())?;
        println!("wrote {}", a[1]);
        return Ok(());
    }
    // UFF: x, y, z copies of each named absolute sensor (same point and position).
    let specs = t.get("sensor").and_then(|v| v.as_array()).cloned().unwrap_or_default();
    let mut points: Vec<(String, toml::Table)> = Vec::new();
    for s in &sensors {
        let spec = specs.iter().filter_map(|v| v.as_table()).find(|x| x.get("name").and_then(|n| n.as_str()) == Some(s)).ok_or_else(|| anyhow::anyhow!("no sensor '{s}' in {}", a[0]))?;
        anyhow::ensure!(!spec.contains_key("relative_to"), "sensor '{s}' is relative to another body: a UFF holds absolute motion");
        points.push((s.clone(), spec.clone()));
    }
    let arr = t.entry("sensor").or_insert(toml::Value::Array(Vec::new())).as_array_mut().ok_or_else(|| anyhow::anyhow!("[[sensor]] is not an array"))?;
    let mut names = Vec::new();
    for (s, spec) in &points {
        for (c, d) in ["x", "y", "z"].iter().zip([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) {
            let mut x = spec.clone();
            let n = format!("{s}__{c}");
            x.insert("name".into(), toml::Value::String(n.clone()));
            x.insert("direction".into(), toml::Value::Array(d.iter().map(|&v| toml::Value::Float(v)).collect()));
            arr.push(toml::Value::Table(x));
            names.push(n);
        }
    }
    let text = toml::to_string(&t)?;
    let model = rotorcms::system::SystemModel::from_str(&text, system, cache, None, &|_| {})?;
    let meas = rotorcms::updating::system::synthetic_measurement(&text, system, cache, &names, &which, None)?;
    let meas = rotorcms::updating::measured::parse_measurement_toml(&meas, Path::new("synthetic.toml"))?;
    let off = std::env::var("ROTORCMS_NODE_OFFSET_MM").ok().map(|v| v.parse::<f64>()).transpose()?.unwrap_or(0.0) * 1e-3;
    // One node per distinct position.
    let mut nodes: Vec<(u64, [f64; 3], usize)> = Vec::new();
    for (k, (s, _)) in points.iter().enumerate() {
        let at = model.sensors.iter().find(|x| &x.name == s).map(|x| x.at).ok_or_else(|| anyhow::anyhow!("sensor '{s}' not in the model"))?;
        let p = [at.x + off, at.y + off, at.z + off];
        if !nodes.iter().any(|n| (0..3).all(|i| (n.1[i] - p[i]).abs() < 1e-9)) {
            nodes.push((nodes.len() as u64 + 1, p, k));
        }
    }
    let mut ds = vec![Dataset::Nodes(Nodes { format: 15, nodes: nodes.iter().map(|n| Node { id: n.0, def_cs: 1, disp_cs: 1, color: 1, xyz: n.1 }).collect() })];
    for (k, m) in meas.modes.modes.iter().enumerate() {
        ds.push(Dataset::Modes55(Mode55 {
            id_lines: [format!("synthetic: {}", a[0]).into_bytes(), a[4..].join(" ").into_bytes(), Vec::new(), Vec::new(), Vec::new()],
            model_type: 1,
            analysis_type: 2,
            data_characteristic: 2,
            specific_data_type: 8,
            data_type: 2,
            ndv: 3,
            int_data: vec![1, k as i64 + 1],
            real_data: vec![m.frequency_hz, 1.0, m.damping_ratio.unwrap_or(0.0), 0.0],
            nodes: nodes.iter().map(|n| n.0).collect(),
            values: nodes.iter().map(|n| (0..3).map(|c| num_complex::Complex64::new(m.shape[3 * n.2 + c].re, 0.0)).collect()).collect(),
        }));
    }
    write_uff(out, &ds, false)?;
    println!("wrote {} ({} nodes, {} modes)", a[1], nodes.len(), meas.modes.modes.len());
    Ok(())
}
