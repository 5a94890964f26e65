//! Synthetic "measured" modes of a system file with some fields changed:
//! `cargo run --release --example system_measurement -- SYSTEM.toml OUT.toml SENSORS MODES PATH=VALUE|PATH*=FACTOR ...`
//! (SENSORS comma-separated sensor names, MODES comma-separated 1-based mode indices). The
//! perturbed model is solved like `rotorcms modes`; frequencies, damping ratios and shapes at
//! the sensors are written as a measured-modes TOML for `rotorcms update`.
use rotorcms::study::ParamValue;
use rotorcms::study::apply::{apply, parse_path};
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(a.len() >= 4, "usage: SYSTEM.toml OUT.toml SENSORS MODES [PATH=VALUE|PATH*=FACTOR ...]");
    let system = Path::new(&a[0]);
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
    let text = rotorcms::updating::system::synthetic_measurement(&toml::to_string(&t)?, system, Path::new("reductions/cache"), &sensors, &which, None)?;
    let head = format!("# synthetic measurement: {} with {}\n", a[0], a[4..].join(" "));
    rotorcms::atomic_write::write_atomic(Path::new(&a[1]), (head + &text).as_bytes())?;
    println!("wrote {}", a[1]);
    Ok(())
}
