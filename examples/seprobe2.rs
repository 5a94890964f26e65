use rotorcms::system::SystemModel;
use rotorcms::reduction::coupling::CouplingKind;
fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let m = SystemModel::load(std::path::Path::new(&a[1]), std::path::Path::new("reductions/cache"), None, &|_| {})?;
    for p in &m.parts {
        let nr = p.se.k.nrows;
        let mut q = vec![0.0; nr];
        let mut cover = vec![0usize; nr];
        for i in &p.se.interfaces {
            if i.kind == CouplingKind::Nodes { for k in 0..i.nodes.len() { q[i.dofs[3*k]] = 1.0; cover[i.dofs[3*k]] += 1; cover[i.dofs[3*k+1]] += 1; cover[i.dofs[3*k+2]] += 1;} }
            else { q[i.dofs[0]] = 1.0; for d in 0..6 { cover[i.dofs[d]] += 1; } }
        }
        let unc = (0..p.se.n_boundary).filter(|&i| cover[i] == 0).count();
        let mut kq = vec![0.0; nr];
        for j in 0..nr { for i in 0..nr { kq[i] += p.se.k.get(i, j) * q[j]; } }
        let e: f64 = (0..nr).map(|i| q[i] * kq[i]).sum();
        let (imax, vmax) = kq.iter().enumerate().fold((0, 0.0f64), |a, (i, v)| if v.abs() > a.1.abs() { (i, *v) } else { a });
        println!("{}: nb {} nr {} uncovered boundary {} e {:.3e} max |Kq| {:.3e} at {}", p.name, p.se.n_boundary, nr, unc, e, vmax, imax);
    }
    Ok(())
}
