use grasp_testbed::models::PaperObject;
fn main() {
    for p in [PaperObject::Plate, PaperObject::Cup, PaperObject::Spoon] {
        let m = p.mesh();
        for (res, conc) in [(64, 0.0025), (64, 0.01), (64, 0.02), (48, 0.02), (96, 0.01)] {
            let t = std::time::Instant::now();
            let parts = m.convex_decomposition(res, conc, 24);
            let vol: f64 = parts.iter().map(|p| p.mass_properties().volume).sum();
            println!(
                "{} res {res} conc {conc}: {} parts, vol {:.2e} vs {:.2e} in {:?}",
                p.name(),
                parts.len(),
                vol,
                m.mass_properties().volume,
                t.elapsed()
            );
        }
    }
}
