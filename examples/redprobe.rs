fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let opts = rotorcms::reduction::command::ReduceOptions { cache_dir: std::path::PathBuf::from("/tmp/redprobe_cache"), ..Default::default() };
    let input = rotorcms::reduction::command::resolve_input(std::path::Path::new(&a[1]), &opts)?;
    let t0 = std::time::Instant::now();
    let last = std::cell::Cell::new(0.0f64);
    let se = rotorcms::reduction::craig_bampton::reduce(&input.name, &input.mesh, &input.interfaces, &input.settings, &|s| {
        let t = t0.elapsed().as_secs_f64();
        eprintln!("{:8.2} (+{:6.2}) {s}", t, t - last.get());
        last.set(t);
    })?;
    eprintln!("nr {} nb {}", se.k.nrows, se.n_boundary);
    Ok(())
}
