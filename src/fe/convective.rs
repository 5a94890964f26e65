//! Convective operators of a spinning axisymmetric body in the inertial (stationary) frame.
//!
//! For a body whose domain is invariant under rotation about an axis (point p, unit e), the
//! displacement can be described in the inertial frame at fixed spatial points Y while the
//! material streams through the mesh with velocity Omega t, t = e x (Y - p). The material
//! velocity is then Omega t + w' + Omega D w with D w = (grad w) t, and the kinetic energy gives,
//! for w = N p:
//!   gyroscopic      G = A - A^T,  A = int rho N^T (D N)      (term  +Omega G p')
//!   convective      B = int rho (D N)^T (D N)                (term  -Omega^2 B p)
//! B of a rigid rotation equals the geometric stiffness of the free-body centrifugal prestress
//! (virial theorem), so B and the stress stiffening K_sigma must be used together: their
//! difference is the genuine centrifugal effect of the elastic body, zero for rigid motion.
//! Both are scalar matrices times the 3x3 identity; returned expanded (3 DOFs per node).

use crate::error::InputError;
use crate::fe::assembly::{Pattern, element_error};
use crate::fe::element;
use crate::mesh::Mesh;
use faer::sparse::SparseColMat;

/// Assemble (G, B) for spin about the axis through `point` with direction `axis` (any length).
/// G is skew-symmetric, B symmetric positive semi-definite, both on the assembly pattern.
pub fn assemble_convective(
    mesh: &Mesh,
    point: [f64; 3],
    axis: [f64; 3],
) -> Result<(SparseColMat<usize, f64>, SparseColMat<usize, f64>), InputError> {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    if !(n.is_finite() && n > 0.0) {
        return Err(InputError::Entity(format!("spin axis {axis:?} must be a non-zero vector")));
    }
    let e = [axis[0] / n, axis[1] / n, axis[2] / n];
    let pattern = Pattern::new(mesh)?;
    let mut mats = pattern.assemble_with(mesh, 2, |ei, buf| {
        let el = &mesh.elements[ei];
        let x: Vec<[f64; 3]> = el.nodes.iter().map(|&k| mesh.coords[k]).collect();
        let rho = mesh.materials[el.material].density;
        let pts = element::mass_integration_points(el.kind, &x).map_err(|err| element_error(el, err))?;
        let nn = el.nodes.len();
        let nd = 3 * nn;
        let (g, b) = buf.split_at_mut(nd * nd);
        let mut gs = vec![0.0; nn * nn];
        let mut bs = vec![0.0; nn * nn];
        let mut d = vec![0.0; nn];
        for ip in &pts {
            let r = [ip.x[0] - point[0], ip.x[1] - point[1], ip.x[2] - point[2]];
            let t = [e[1] * r[2] - e[2] * r[1], e[2] * r[0] - e[0] * r[2], e[0] * r[1] - e[1] * r[0]];
            for (dj, g) in d.iter_mut().zip(&ip.dndx) {
                *dj = g[0] * t[0] + g[1] * t[1] + g[2] * t[2];
            }
            let w = rho * ip.weight;
            for i in 0..nn {
                for j in 0..nn {
                    gs[i * nn + j] += w * (ip.n[i] * d[j] - ip.n[j] * d[i]);
                    bs[i * nn + j] += w * d[i] * d[j];
                }
            }
        }
        for i in 0..nn {
            for j in 0..nn {
                for c in 0..3 {
                    g[(3 * i + c) * nd + 3 * j + c] = gs[i * nn + j];
                    b[(3 * i + c) * nd + 3 * j + c] = bs[i * nn + j];
                }
            }
        }
        Ok(())
    })?;
    let b = mats.pop().ok_or_else(|| InputError::Entity("convective assembly produced no matrix".into()))?;
    let g = mats.pop().ok_or_else(|| InputError::Entity("convective assembly produced no matrix".into()))?;
    Ok((g, b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generators;

    /// Rigid tilt of a solid disk: the gyroscopic coupling of (theta_x, theta_y) is the polar
    /// moment Ip, and the convective term of a tilt is Ip/2 (what the centrifugal prestress
    /// cancels), both from the analytic inertia of an annulus.
    #[test]
    fn rigid_tilt_of_annulus_gives_polar_moment() {
        let toml = r#"
[part]
kind = "tube"
name = "disk"
units = "SI"
outer_diameter = 0.4
wall = 0.15
length = 0.05
n_circumferential = 48
n_radial = 3
n_axial = 2
material = "steel"

[[material]]
name = "steel"
youngs_modulus = 210e9
poisson_ratio = 0.3
density = 7850.0
"#;
        let def = generators::parse_part_toml(toml, std::path::Path::new("disk.toml")).expect("part");
        let mesh = generators::generate(&def).expect("mesh");
        let (g, b) = assemble_convective(&mesh, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]).expect("ops");
        let rho = mesh.materials[0].density;
        let (ro, ri, h) = (0.2f64, 0.05f64, 0.05f64);
        let ip = rho * std::f64::consts::PI * h * (ro.powi(4) - ri.powi(4)) / 2.0;
        // tilt fields w = theta x (Y - c), c = disk centre
        let zc = mesh.coords.iter().map(|x| x[2]).sum::<f64>() / mesh.coords.len() as f64;
        let field = |th: [f64; 3]| -> Vec<f64> {
            let mut u = vec![0.0; 3 * mesh.coords.len()];
            for (k, x) in mesh.coords.iter().enumerate() {
                let r = [x[0], x[1], x[2] - zc];
                u[3 * k] = th[1] * r[2] - th[2] * r[1];
                u[3 * k + 1] = th[2] * r[0] - th[0] * r[2];
                u[3 * k + 2] = th[0] * r[1] - th[1] * r[0];
            }
            u
        };
        let ux = field([1.0, 0.0, 0.0]);
        let uy = field([0.0, 1.0, 0.0]);
        let quad = |a: &SparseColMat<usize, f64>, x: &[f64], y: &[f64]| {
            let xm = faer::MatRef::from_column_major_slice(y, y.len(), 1);
            let ay = a * xm;
            x.iter().enumerate().map(|(i, v)| v * ay[(i, 0)]).sum::<f64>()
        };
        // theta_x equation gets +Omega * Ip * theta_y' : G_xy = Ip
        let gxy = quad(&g, &ux, &uy);
        assert!((gxy - ip).abs() < 2e-3 * ip, "G_xy {gxy} vs Ip {ip}");
        let bxx = quad(&b, &ux, &ux);
        assert!((bxx - ip / 2.0).abs() < 2e-3 * ip, "B_xx {bxx} vs Ip/2 {}", ip / 2.0);
        // translations do not convect
        let tx: Vec<f64> = (0..3 * mesh.coords.len()).map(|i| if i % 3 == 0 { 1.0 } else { 0.0 }).collect();
        assert!(quad(&b, &tx, &tx).abs() < 1e-9 * ip);
        assert!(quad(&g, &tx, &uy).abs() < 1e-9 * ip);
    }
}
