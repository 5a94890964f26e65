//! Cost of one model evaluation in the diagnosis fits, old path (modal analysis to a frequency
//! limit with Sturm counts: three factorizations) against the fixed-count path (one
//! factorization), interleaved so both see the same machine load. Prints seconds per call.
//! Run: cargo run --release --example diagnosis_eval_cost

use rotorcms::diagnosis::bench::BENCH_PART;
use rotorcms::diagnosis::gap::{evaluate, evaluate_modes};
use rotorcms::mesh::generators::{generate, parse_part_toml};
use std::path::Path;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let def = parse_part_toml(BENCH_PART, Path::new("bench_part.toml"))?;
    let mesh = generate(&def)?;
    // The bench's limit: 1.3 x 1.1 x the 9th typed mode of the truth (about 11.5 kHz).
    let fmax = 11_468.0;
    let nominal = evaluate(&mesh, fmax, false)?;
    let n = nominal.modes.iter().map(|m| m.members.len()).sum::<usize>();
    println!("{} DOF, {} elastic modes below {fmax} Hz", mesh.dof_count(), n);
    let (mut t_old, mut t_new) = (0.0, 0.0);
    let reps = 10;
    for _ in 0..reps {
        let t = Instant::now();
        let a = evaluate(&mesh, fmax, false)?;
        t_old += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let b = evaluate_modes(&mesh, n)?;
        t_new += t.elapsed().as_secs_f64();
        let worst = a.modes.iter().zip(&b.modes).map(|(x, y)| (x.frequency_hz / y.frequency_hz - 1.0).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "paths disagree by {worst:e}");
    }
    println!("fmax + Sturm path: {:.3} s per evaluation", t_old / reps as f64);
    println!("fixed-count path:  {:.3} s per evaluation", t_new / reps as f64);
    Ok(())
}
