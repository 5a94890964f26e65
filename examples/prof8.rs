//! Profile the linear analyses of study variants: `cargo run --release --example prof8 --
//! STUDY.toml [INDEX...]`. Each variant runs on a one-thread rayon pool (as in a study); prints
//! the timings of assembly, modes, Campbell and the harmonic order responses (best of 3), and
//! the modal frequencies at full precision (for accuracy comparisons between solver versions).
use rotorcms::study;
use rotorcms::system::commands::Solved;
use rotorcms::system::linear;
use rotorcms::study::outputs::thread_cpu_seconds as cpu;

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
            let t = cpu();
            let model = prep.load(v, &cache)?;
            let t_load = cpu() - t;
            let mut best = [f64::INFINITY; 4];
            let mut freqs = Vec::new();
            let mut solved = None;
            for _ in 0..3 {
                let t = cpu();
                let sys = linear::assemble(&model, model.spec.analysis.stress_stiffening, &[])?;
                let ta = cpu() - t;
                let t = cpu();
                let basis = linear::modal_basis(&sys, model.spec.analysis.modes, model.spec.analysis.full_limit)?;
                let tm = cpu() - t;
                best[0] = best[0].min(ta);
                best[1] = best[1].min(tm);
                freqs = basis.frequencies_hz.clone();
                solved = Some((sys, basis));
            }
            let (sys, basis) = solved.unwrap();
            // Rayleigh quotients x^T K x / x^T M x with the assembled matrices (independent of
            // the solver's factorization) and the true relative residuals.
            let kx = sys.k.as_ref() * &basis.phi;
            let mx = sys.m.as_ref() * &basis.phi;
            let kt = sys.k.as_ref().transpose().to_col_major()?;
            let asym = (&kt.to_dense() - &sys.k.to_dense()).norm_max() / sys.k.to_dense().norm_max();
            let mt = sys.m.as_ref().transpose().to_col_major()?;
            let asym_m = (&mt.to_dense() - &sys.m.to_dense()).norm_max() / sys.m.to_dense().norm_max();
            println!("variant {i}: asymmetry max|K - K^T| / max|K| = {asym:.2e}, of M {asym_m:.2e}");
            let mut rq = Vec::new();
            let mut res: f64 = 0.0;
            for j in 0..basis.phi.ncols() {
                let (x, k, m) = (basis.phi.col(j), kx.col(j), mx.col(j));
                let xk: f64 = (0..sys.n).map(|i| x[i] * k[i]).sum();
                let xm: f64 = (0..sys.n).map(|i| x[i] * m[i]).sum();
                let l = xk / xm;
                rq.push(rotorcms::eigen::lambda_to_hz(l));
                let r: f64 = (0..sys.n).map(|i| (k[i] - l * m[i]).powi(2)).sum::<f64>().sqrt();
                let nk: f64 = (0..sys.n).map(|i| k[i].powi(2)).sum::<f64>().sqrt();
                let nm: f64 = (0..sys.n).map(|i| m[i].powi(2)).sum::<f64>().sqrt();
                res = res.max(r / nk.max(l.abs() * nm));
                if std::env::var_os("PROF8_RES").is_some() { eprintln!("mode {j}: lambda {l:.6e} |Kx| {nk:.3e} lambda|Mx| {:.3e} |r| {r:.3e}", l.abs() * nm); }
            }
            println!("rq {}", rq.iter().map(|f| format!("{f:.17e}")).collect::<Vec<_>>().join(" "));
            println!("max true relative residual (Rayleigh quotient) {res:.2e}");
            let speeds: Vec<f64> = (0..60).map(|k| 8800.0 * k as f64 / 59.0).collect();
            let sv = Solved { model, sys, basis, timing_s: [0.0; 3] };
            for _ in 0..3 {
                let t = cpu();
                let c = linear::campbell(&sv.model, &sv.basis, &speeds, None, sv.model.spec.analysis.f_max_hz)?;
                best[2] = best[2].min(cpu() - t);
                std::hint::black_box(c);
                let t = cpu();
                let (loads, _) = rotorcms::system::runup::rotating_loads(&sv, true, true)?;
                for &rpm in &speeds {
                    std::hint::black_box(rotorcms::system::runup::harmonic_response(&sv, &loads, rpm * std::f64::consts::TAU / 60.0)?);
                }
                best[3] = best[3].min(cpu() - t);
            }
            println!("variant {i}: n = {}, modes {}; load {t_load:.3} s, assembly {:.3} s, modes {:.3} s, campbell {:.3} s, harmonic {:.3} s", sv.sys.n, freqs.len(), best[0], best[1], best[2], best[3]);
            println!("freqs {}", freqs.iter().map(|f| format!("{f:.17e}")).collect::<Vec<_>>().join(" "));
            Ok(())
        })?;
    }
    Ok(())
}
