use rotorcms::system::SystemModel;
fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let m = SystemModel::load(std::path::Path::new(&a[1]), std::path::Path::new("reductions/cache"), None, &|_| {})?;
    for p in &m.parts {
        let f = p.se.frequencies_hz(&[])?;
        println!("{} free-free: {:?}", p.name, f.iter().take(9).map(|x| (x*100.0).round()/100.0).collect::<Vec<_>>());
        for i in &p.se.interfaces {
            let f = p.se.frequencies_hz(&i.dofs)?;
            println!("{} fixed at {} ({} dofs): {:?}", p.name, i.name, i.dofs.len(), f.iter().take(8).map(|x| x.round()).collect::<Vec<_>>());
        }
    }
    Ok(())
}
