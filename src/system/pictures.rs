//! Pictures of system modes: every part's mesh placed in system coordinates, undeformed and
//! deformed with the mode, as one wireframe.

use super::linear::{ModalBasis, RestMode, part_displacements};
use super::model::SystemModel;
use crate::mesh::Mesh;
use std::path::Path;

/// All parts merged into one mesh in system coordinates (for pictures only).
pub fn merged_mesh(model: &SystemModel) -> Mesh {
    let mut m = Mesh::default();
    for p in &model.parts {
        let off = m.coords.len();
        for x in &p.mesh.coords {
            let y = p.to_system(*x);
            m.coords.push([y.x, y.y, y.z]);
            m.node_ids.push((m.coords.len()) as u64);
        }
        for e in &p.mesh.elements {
            let mut e2 = e.clone();
            e2.nodes.iter_mut().for_each(|n| *n += off);
            e2.material = 0;
            m.elements.push(e2);
        }
    }
    m
}

/// Wireframe picture of mode `mode` (a mode at rest of `basis`).
pub fn plot_system_mode(model: &SystemModel, basis: &ModalBasis, mode: &RestMode, path: &Path) -> anyhow::Result<()> {
    let mesh = merged_mesh(model);
    let j = mode.index - 1;
    let q: Vec<f64> = (0..basis.phi.nrows()).map(|i| basis.phi[(i, j)]).collect();
    let mut u = Vec::with_capacity(3 * mesh.coords.len());
    for pi in 0..model.parts.len() {
        for d in part_displacements(model, pi, &q)? {
            u.extend_from_slice(&[d.x, d.y, d.z]);
        }
    }
    let strain: Vec<String> = mode.strain_energy.iter().take(2).map(|(n, v)| format!("{n} {:.0} %", 100.0 * v)).collect();
    let title = format!("mode {} at rest, {:.1} Hz, {}: strain energy in {}", mode.index, mode.frequency_hz, mode.kind, strain.join(", "));
    crate::plot::mode_shape::plot_mode_shape(&mesh, &u, &title, path, 0.08)
}
