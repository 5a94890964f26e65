use rotorcms::system::{SystemModel, linear};
fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let t0 = std::time::Instant::now();
    let m = SystemModel::load(std::path::Path::new(&a[1]), std::path::Path::new("reductions/cache"), None, &|s| eprintln!("{s}"))?;
    eprintln!("loaded {:.2}s ndof {}", t0.elapsed().as_secs_f64(), m.ndof);
    for c in &m.connectors { eprintln!("connector {} {} dofs {}", c.name, c.law, c.dofs.len()); }
    let ss = a.get(3).map(|s| s == "ss").unwrap_or(false);
    let sys = linear::assemble(&m, ss, &[])?;
    for (n, c, e) in linear::rigid_body_check(&m, &sys) { if e > 1e-8 { eprintln!("rigid check: {n} motion {c}: {e:.2e}"); } }
    let b = linear::modal_basis(&sys, m.spec.analysis.modes, m.spec.analysis.full_limit)?;
    eprintln!("basis {:.2}s", t0.elapsed().as_secs_f64());
    for r in linear::rest_modes(&m, &sys, &b)?.iter().take(12) { println!("{:9.3} {} {}", r.frequency_hz, r.kind, r.description); }
    let rpm: f64 = a[2].parse()?;
    let c = linear::campbell(&m, &b, &[0.0, rpm], None, m.spec.analysis.f_max_hz)?;
    for br in &c.modes { println!("{:9.3} -> {:9.3} {:?}", br.frequencies_hz[0], br.frequencies_hz[1], br.whirl[1]); }
    eprintln!("done {:.2}s", t0.elapsed().as_secs_f64());
    Ok(())
}
