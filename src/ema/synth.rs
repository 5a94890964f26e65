//! Synthetic FRFs of a known modal model (for benchmarks and tests): modal superposition of
//! mass-normalized real modes with viscous modal damping, measured at a set of response DOFs
//! for a few excitation DOFs, with complex noise relative to the FRF magnitude and a random
//! calibration gain per response channel (what a real sensor set adds).

use super::identify::{Dof, FrfKind, FrfSet};
use num_complex::Complex64;
use std::f64::consts::PI;

/// A modal model seen at the measured DOFs.
#[derive(Debug, Clone)]
pub struct ModalModel {
    /// Natural frequencies (Hz).
    pub frequency_hz: Vec<f64>,
    /// Viscous damping ratios, one per mode.
    pub damping_ratio: Vec<f64>,
    /// Mass-normalized shapes at the response DOFs, `[mode][output]`.
    pub at_outputs: Vec<Vec<f64>>,
    /// Mass-normalized shapes at the excitation DOFs, `[mode][input]`.
    pub at_inputs: Vec<Vec<f64>>,
}

/// How the FRFs are "measured".
#[derive(Debug, Clone)]
pub struct Measurement {
    /// Frequency lines (Hz).
    pub freq_hz: Vec<f64>,
    /// Response DOFs (labels written with the FRFs).
    pub outputs: Vec<Dof>,
    /// Excitation DOFs.
    pub inputs: Vec<Dof>,
    /// What the FRFs are.
    pub kind: FrfKind,
    /// Noise, 1 sigma relative to |H| per line (complex, isotropic: each of re and im gets
    /// `noise |H| / sqrt 2`).
    pub noise: f64,
    /// Sensor calibration error, 1 sigma of the gain per response channel (1 + sd N(0, 1)).
    pub calibration_sd: f64,
    /// Node coordinates written with the FRFs.
    pub node_coords: Vec<(u64, [f64; 3])>,
}

/// FRFs of `model` as `meas` describes; `normal` draws standard normal numbers (the caller's
/// seeded generator, so a benchmark reproduces). Returns the set and the drawn gains.
pub fn synthesize(model: &ModalModel, meas: &Measurement, normal: &mut dyn FnMut() -> f64) -> anyhow::Result<(FrfSet, Vec<f64>)> {
    let nm = model.frequency_hz.len();
    if model.damping_ratio.len() != nm || model.at_outputs.len() != nm || model.at_inputs.len() != nm {
        anyhow::bail!("modal model: {nm} frequencies but {} damping ratios, {} output shapes, {} input shapes", model.damping_ratio.len(), model.at_outputs.len(), model.at_inputs.len());
    }
    let no = meas.outputs.len();
    let ni = meas.inputs.len();
    for m in 0..nm {
        if model.at_outputs[m].len() != no || model.at_inputs[m].len() != ni {
            anyhow::bail!("modal model: mode {} has {} output / {} input values for {no} outputs / {ni} inputs", m + 1, model.at_outputs[m].len(), model.at_inputs[m].len());
        }
    }
    let gains: Vec<f64> = (0..no).map(|_| 1.0 + meas.calibration_sd * normal()).collect();
    let mut h = vec![vec![vec![Complex64::new(0.0, 0.0); meas.freq_hz.len()]; ni]; no];
    for (k, &f) in meas.freq_hz.iter().enumerate() {
        let w = 2.0 * PI * f;
        let iw = Complex64::new(0.0, w);
        // Modal denominators once per line: receptance 1 / (w_r^2 - w^2 + 2 i zeta_r w_r w).
        let g: Vec<Complex64> = (0..nm)
            .map(|m| {
                let wr = 2.0 * PI * model.frequency_hz[m];
                1.0 / Complex64::new(wr * wr - w * w, 2.0 * model.damping_ratio[m] * wr * w)
            })
            .collect();
        let factor = match meas.kind {
            FrfKind::Receptance => Complex64::new(1.0, 0.0),
            FrfKind::Mobility => iw,
            FrfKind::Accelerance => iw * iw,
        };
        for o in 0..no {
            for i in 0..ni {
                let mut v = Complex64::new(0.0, 0.0);
                for m in 0..nm {
                    v += g[m] * (model.at_outputs[m][o] * model.at_inputs[m][i]);
                }
                v *= factor;
                let a = v.norm() * meas.noise / 2f64.sqrt();
                h[o][i][k] = gains[o] * (v + Complex64::new(a * normal(), a * normal()));
            }
        }
    }
    Ok((
        FrfSet { freq_hz: meas.freq_hz.clone(), outputs: meas.outputs.clone(), inputs: meas.inputs.clone(), h, kind: meas.kind, node_coords: meas.node_coords.clone(), notes: Vec::new() },
        gains,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_mode_peak_and_static_limit() {
        // One mode, unit modal mass, shape 1 at both DOFs: receptance at w_r is 1/(2 i zeta w_r^2).
        let model = ModalModel { frequency_hz: vec![100.0], damping_ratio: vec![0.01], at_outputs: vec![vec![1.0]], at_inputs: vec![vec![1.0]] };
        let meas = Measurement { freq_hz: vec![0.0, 100.0], outputs: vec![(1, 1)], inputs: vec![(1, 1)], kind: FrfKind::Receptance, noise: 0.0, calibration_sd: 0.0, node_coords: vec![] };
        let (set, g) = synthesize(&model, &meas, &mut || 0.0).unwrap();
        let wr = 2.0 * PI * 100.0;
        assert!((set.h[0][0][0].re - 1.0 / (wr * wr)).abs() < 1e-15);
        let peak = set.h[0][0][1];
        assert!((peak.im + 1.0 / (2.0 * 0.01 * wr * wr)).abs() < 1e-12 && peak.re.abs() < 1e-12);
        assert_eq!(g, vec![1.0]);
    }
}
