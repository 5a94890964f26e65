//! Profile the linear analyses of study variants: `cargo run --release --example prof8 --
//! STUDY.toml [INDEX...]`. Each variant runs on a one-thread rayon pool (as in a study); prints
//! the timings of assembly, modes, Campbell and the harmonic order responses (best of 3), and
//! the modal frequencies at full precision (for accuracy comparisons between solver versions).
use rotorcms::study;
use rotorcms::system::commands::{SystemOptions, Solved, solve_loaded};
use rotorcms::system::linear;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let s = study::spec::Study::load(std::path::Path::new(&a[1]))?;
    let prep = study::prepare(s)?;
    let idx: Vec<usize> = if a.len() > 2 { a[2..].iter().map(|x| x.parse().unwrap()).collect() } else { vec![0] };
    let cache = std::path::PathBuf::from("reductions/cache");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    for i in idx {
        let v = &prep.variants[i];
        pool.install(|| -> anyhow::Result<()> {
            let t = Instant::now();
            let model = prep.load(v, &cache)?;
            let t_load = t.elapsed().as_secs_f64();
            let opts = SystemOptions { cache_dir: cache.clone(), ..Default::default() };
            let mut best = [f64::INFINITY; 4];
            let mut freqs = Vec::new();
            let mut solved = None;
            for _ in 0..3 {
                let (sys, basis, [ta, tm]) = solve_loaded(&model, &opts, &|_| {})?;
                best[0] = best[0].min(ta);
                best[1] = best[1].min(tm);
                freqs = basis.frequencies_hz.clone();
                solved = Some((sys, basis));
            }
            let (sys, basis) = solved.unwrap();
            let speeds: Vec<f64> = (0..60).map(|k| 8800.0 * k as f64 / 59.0).collect();
            let sv = Solved { model, sys, basis, timing_s: [0.0; 3] };
            for _ in 0..3 {
                let t = Instant::now();
                let c = linear::campbell(&sv.model, &sv.basis, &speeds, None, sv.model.spec.analysis.f_max_hz)?;
                best[2] = best[2].min(t.elapsed().as_secs_f64());
                std::hint::black_box(c);
                let t = Instant::now();
                let (loads, _) = rotorcms::system::runup::rotating_loads(&sv, true, true)?;
                for &rpm in &speeds {
                    std::hint::black_box(rotorcms::system::runup::harmonic_response(&sv, &loads, rpm * std::f64::consts::TAU / 60.0)?);
                }
                best[3] = best[3].min(t.elapsed().as_secs_f64());
            }
            println!("variant {i}: n = {}, modes {}; load {t_load:.3} s, assembly {:.3} s, modes {:.3} s, campbell {:.3} s, harmonic {:.3} s", sv.sys.n, freqs.len(), best[0], best[1], best[2], best[3]);
            println!("freqs {}", freqs.iter().map(|f| format!("{f:.17e}")).collect::<Vec<_>>().join(" "));
            Ok(())
        })?;
    }
    Ok(())
}
