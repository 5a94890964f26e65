//! Print the part blocks of a study variant (sizes, boundary/modal DOFs, coupling magnitudes).
use rotorcms::study;
fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let s = study::spec::Study::load(std::path::Path::new(&a[1]))?;
    let prep = study::prepare(s)?;
    let cache = std::path::PathBuf::from("reductions/cache");
    let model = prep.load(&prep.variants[0], &cache)?;
    println!("ndof {} rigid {} connectors {}", model.ndof, model.rigid.len(), model.connectors.len());
    for p in &model.parts {
        let k = p.se.k.to_faer();
        let (nb, nm) = (p.se.n_boundary, p.se.n_modal);
        let kmax = k.norm_max();
        let mut kbm: f64 = 0.0;
        for i in 0..nb { for j in nb..nb + nm { kbm = kbm.max(k[(i, j)].abs()); } }
        let mut kmm: f64 = 0.0;
        for i in nb..nb + nm { for j in nb..nb + nm { if i != j { kmm = kmm.max(k[(i, j)].abs()); } } }
        println!("{}: offset {} n {} nb {} nm {} |K| {:.3e} |K_bm| {:.3e} |K_mm offdiag| {:.3e}", p.name, p.offset, k.nrows(), nb, nm, kmax, kbm, kmm);
    }
    for c in &model.connectors {
        let mut per = std::collections::BTreeMap::new();
        for &d in &c.dofs { let pn = model.parts.iter().find(|p| d >= p.offset && d < p.offset + p.se.k.to_faer().nrows()).map(|p| p.name.clone()).unwrap_or("rigid".into()); *per.entry(pn).or_insert(0) += 1; }
        let nnz = (0..c.dofs.len()).flat_map(|a| (0..c.dofs.len()).map(move |b| (a, b))).filter(|&(a, b)| c.k[(a, b)] != 0.0).count();
        println!("connector {} dofs {} k nnz {} {:?}", c.name, c.dofs.len(), nnz, per);
    }
    Ok(())
}
