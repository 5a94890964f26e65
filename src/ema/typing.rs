//! Mode types of measured modes from their shapes at the measured points, by the same
//! circumferential-harmonic classification the model's modes get (`modal::mode_type::classify`):
//! bending, ovalization (wave number), torsion, longitudinal, radial.
//!
//! A measured shape is complex; it is turned into the real shape closest to it (rotated by the
//! phase that maximizes the real part's norm) before it is classified. Only translation DOFs
//! (directions 1..3, sign allowed) at points with coordinates are used; a direction that is not
//! measured at a point counts as zero there. How many wave numbers the sensor set can tell
//! apart is the sensor layout's business: M points equally spaced around a station resolve
//! wave numbers below M/2 (higher ones alias).

use super::MeasuredModes;
use crate::modal::mode_type::{AxisFrame, ModeFamily, ModeType, classify_up_to};
use num_complex::Complex64;

/// Real shape closest to a complex one: `Re(phi e^{-i a})` with the angle `a` that maximizes
/// its norm (the principal direction of the points `phi_k` in the complex plane).
pub fn realize(phi: &[Complex64]) -> Vec<f64> {
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for z in phi {
        sxx += z.re * z.re;
        syy += z.im * z.im;
        sxy += z.re * z.im;
    }
    let a = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let r = Complex64::from_polar(1.0, -a);
    phi.iter().map(|z| (z * r).re).collect()
}

/// Classify every measured mode with a shape; returns one type per mode (None: no shape or no
/// usable point). `frame`: the part axis when known (else the principal axis of the points).
pub fn classify_measured(meas: &MeasuredModes, frame: Option<&AxisFrame>) -> Vec<Option<ModeType>> {
    let coords: std::collections::HashMap<u64, [f64; 3]> = meas.node_coords.iter().copied().collect();
    // Points in first-seen order and, per measured DOF, (point, component, sign).
    let mut points: Vec<u64> = Vec::new();
    let mut map: Vec<Option<(usize, usize, f64)>> = Vec::new();
    for &(node, dir) in &meas.dofs {
        let d = dir.unsigned_abs() as usize;
        let Some(_) = coords.get(&(node.max(0) as u64)).filter(|_| (1..=3).contains(&d) && node >= 0) else {
            map.push(None);
            continue;
        };
        let p = match points.iter().position(|&q| q == node as u64) {
            Some(p) => p,
            None => {
                points.push(node as u64);
                points.len() - 1
            }
        };
        map.push(Some((p, d - 1, if dir < 0 { -1.0 } else { 1.0 })));
    }
    if points.is_empty() {
        return vec![None; meas.modes.len()];
    }
    let xyz: Vec<[f64; 3]> = points.iter().map(|p| coords[p]).collect();
    let own;
    let frame = match frame {
        Some(f) => f,
        None => {
            own = AxisFrame::from_points(&xyz);
            &own
        }
    };
    let max_wave = resolvable_wave_number(&xyz, frame);
    meas.modes
        .iter()
        .map(|m| {
            if m.shape.len() != meas.dofs.len() {
                return None;
            }
            let re = realize(&m.shape);
            let mut u = vec![0.0; 3 * points.len()];
            for (v, slot) in re.iter().zip(&map) {
                if let Some((p, c, s)) = slot {
                    u[3 * p + c] += s * v;
                }
            }
            Some(classify_up_to(&xyz, &u, frame, max_wave))
        })
        .collect()
}

/// Highest wave number the points resolve without aliasing: below half the fewest points
/// around any station (points grouped by axial position, within 1e-3 of the part length).
pub fn resolvable_wave_number(xyz: &[[f64; 3]], frame: &AxisFrame) -> usize {
    let mut z: Vec<f64> = xyz.iter().map(|p| frame.cylindrical(*p).2).collect();
    z.sort_by(f64::total_cmp);
    let span = (z.last().copied().unwrap_or(0.0) - z.first().copied().unwrap_or(0.0)).max(1e-12);
    let mut counts = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for v in z {
        if v - last > 1e-3 * span {
            counts.push(0usize);
        }
        last = v;
        if let Some(c) = counts.last_mut() {
            *c += 1;
        }
    }
    let m = counts.into_iter().min().unwrap_or(0);
    (m.saturating_sub(1)) / 2
}

/// Set `mode_type` of the measured modes that have none from their shapes ("other" stays
/// untyped: it is then paired by frequency); orders are left to the rank within the type.
/// Returns how many modes were typed.
pub fn type_measured(meas: &mut MeasuredModes, frame: Option<&AxisFrame>) -> usize {
    let types = classify_measured(meas, frame);
    let mut n = 0;
    for (m, t) in meas.modes.iter_mut().zip(types) {
        if m.mode_type.is_some() {
            continue;
        }
        if let Some(t) = t.filter(|t| t.family != ModeFamily::Other) {
            m.mode_type = Some(t.family.name().to_string());
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ema::MeasuredMode;

    #[test]
    fn six_points_around_tell_bending_from_ovalization_and_torsion() {
        // 5 stations x 6 angles, triaxial, shapes rotated by an arbitrary complex phase.
        let mut m = MeasuredModes::default();
        let mut id = 1u64;
        for s in 0..5 {
            for a in 0..6 {
                let th = a as f64 * std::f64::consts::TAU / 6.0;
                m.node_coords.push((id, [0.02 * th.cos(), 0.02 * th.sin(), 0.05 * s as f64]));
                for d in 1..=3 {
                    m.dofs.push((id as i64, d));
                }
                id += 1;
            }
        }
        let rot = Complex64::from_polar(1.0, 0.7);
        let shape = |g: &dyn Fn(f64, f64) -> [f64; 3]| -> Vec<Complex64> {
            m.node_coords.iter().flat_map(|(_, p)| g(p[1].atan2(p[0]), p[2])).map(|v| rot * v).collect()
        };
        let bend = shape(&|_, z| [(z * 15.0).cos(), 0.0, 0.0]);
        let oval = shape(&|th, z| {
            let ur = (2.0 * th).cos() * (1.0 + z);
            let ut = -0.5 * (2.0 * th).sin() * (1.0 + z);
            [ur * th.cos() - ut * th.sin(), ur * th.sin() + ut * th.cos(), 0.0]
        });
        let tors = shape(&|th, z| [-th.sin() * z, th.cos() * z, 0.0]);
        let long = shape(&|_, z| [0.0, 0.0, (z * 10.0).cos()]);
        for s in [bend, oval, tors, long] {
            m.modes.push(MeasuredMode { frequency_hz: 1.0, damping_ratio: None, mode_type: None, order: None, shape: s });
        }
        assert_eq!(type_measured(&mut m, None), 4);
        let names: Vec<&str> = m.modes.iter().map(|x| x.mode_type.as_deref().unwrap()).collect();
        assert_eq!(names, ["bending", "ovalization", "torsion", "longitudinal"]);
    }
}
