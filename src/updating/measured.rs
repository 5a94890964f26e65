//! The measurement an update runs against: measured modes plus an optional measured mass and
//! per-mode weights. TOML tables are read here (the EMA reader's format plus `mass_kg` and
//! `weight`); other files (UFF) go through `ema::read_measured`.

use crate::ema::{MeasuredMode, MeasuredModes, read_measured};
use crate::error::InputError;
use std::path::Path;

/// Measured modes, mass and weights.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct UpdateMeasurement {
    /// The modes, by frequency.
    pub modes: MeasuredModes,
    /// Measured mass (kg), when given (`mass_kg = ..` at the top of the TOML).
    pub mass_kg: Option<f64>,
    /// Per-mode weights (`weight = ..` in `[[mode]]`, default 1), in the order of `modes`.
    pub weights: Option<Vec<f64>>,
}

/// Parse a measured-modes TOML: `units = "SI"`, optional `mass_kg`, `[[mode]] frequency_hz,
/// damping_ratio, type, order, weight`.
pub fn parse_measurement_toml(text: &str, path: &Path) -> Result<UpdateMeasurement, InputError> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Mode {
        frequency_hz: f64,
        damping_ratio: Option<f64>,
        #[serde(rename = "type")]
        mode_type: Option<String>,
        order: Option<u32>,
        weight: Option<f64>,
        /// Real shape at the system sensors named by `sensors` (system updating).
        shape: Option<Vec<f64>>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Table {
        units: Option<String>,
        mass_kg: Option<f64>,
        /// Sensor names of the system file the shapes are given at (system updating).
        sensors: Option<Vec<String>>,
        #[serde(default)]
        mode: Vec<Mode>,
    }
    let line_at = |off: usize| text[..off.min(text.len())].matches('\n').count() + 1;
    let t: Table = toml::from_str(text)
        .map_err(|e| InputError::at_line(path, e.span().map(|s| line_at(s.start)).unwrap_or(1), e.message().trim().to_string()))?;
    if let Some(u) = &t.units
        && !u.eq_ignore_ascii_case("SI")
    {
        return Err(InputError::in_file(path, format!("units = \"{u}\": only \"SI\" (Hz, kg) is supported")));
    }
    if let Some(m) = t.mass_kg
        && !(m.is_finite() && m > 0.0)
    {
        return Err(InputError::in_file(path, format!("mass_kg {m} must be positive")));
    }
    if t.mode.is_empty() {
        return Err(InputError::in_file(path, "no [[mode]] given"));
    }
    let mut rows = Vec::new();
    for (k, m) in t.mode.into_iter().enumerate() {
        if !(m.frequency_hz.is_finite() && m.frequency_hz > 0.0) {
            return Err(InputError::in_file(path, format!("mode {}: frequency_hz {} must be positive", k + 1, m.frequency_hz)));
        }
        if let Some(z) = m.damping_ratio
            && !(z.is_finite() && (0.0..1.0).contains(&z))
        {
            return Err(InputError::in_file(path, format!("mode {}: damping_ratio {z} must be in [0, 1)", k + 1)));
        }
        let w = m.weight.unwrap_or(1.0);
        if !(w.is_finite() && w >= 0.0) {
            return Err(InputError::in_file(path, format!("mode {}: weight {w} must be >= 0", k + 1)));
        }
        let shape: Vec<num_complex::Complex64> = m.shape.unwrap_or_default().into_iter().map(|x| num_complex::Complex64::new(x, 0.0)).collect();
        let ns = t.sensors.as_ref().map_or(0, |s| s.len());
        if !shape.is_empty() && shape.len() != ns {
            return Err(InputError::in_file(path, format!("mode {}: shape has {} values for {ns} sensors (give `sensors = [..]` at the top, one name per shape value)", k + 1, shape.len())));
        }
        if shape.iter().any(|z| !z.re.is_finite()) {
            return Err(InputError::in_file(path, format!("mode {}: shape values must be finite", k + 1)));
        }
        rows.push((MeasuredMode { frequency_hz: m.frequency_hz, damping_ratio: m.damping_ratio, mode_type: m.mode_type, order: m.order, shape }, w));
    }
    rows.sort_by(|a, b| a.0.frequency_hz.total_cmp(&b.0.frequency_hz));
    let weights: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let any_weight = weights.iter().any(|&w| w != 1.0);
    Ok(UpdateMeasurement {
        modes: MeasuredModes { modes: rows.into_iter().map(|r| r.0).collect(), dofs: Vec::new(), node_coords: Vec::new() },
        mass_kg: t.mass_kg,
        weights: any_weight.then_some(weights),
    })
}

/// Read a measurement: TOML here, anything else (UFF) through the EMA reader.
pub fn read_measurement(path: &Path) -> anyhow::Result<UpdateMeasurement> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) {
        let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
        return Ok(parse_measurement_toml(&text, path)?);
    }
    Ok(UpdateMeasurement { modes: read_measured(path)?, mass_kg: None, weights: None })
}

/// The `sensors = [..]` list of a measured-modes TOML (names of system sensors at which the
/// `shape` values of the modes are given); empty for other files or when absent.
pub fn read_sensor_names(path: &Path) -> anyhow::Result<Vec<String>> {
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml")) {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    let v: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(path, e.message().trim().to_string()))?;
    match v.get("sensors") {
        None => Ok(Vec::new()),
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|x| x.as_str().map(str::to_string).ok_or_else(|| InputError::in_file(path, "sensors: expected a list of sensor names").into()))
            .collect(),
        Some(_) => Err(InputError::in_file(path, "sensors: expected a list of sensor names").into()),
    }
}

/// The TOML text of a measurement (for writing synthetic test data).
pub fn measurement_toml(m: &UpdateMeasurement) -> String {
    let mut s = String::from("units = \"SI\"\n");
    if let Some(mk) = m.mass_kg {
        s += &format!("mass_kg = {mk:e}\n");
    }
    for (k, md) in m.modes.modes.iter().enumerate() {
        s += &format!("\n[[mode]]\nfrequency_hz = {:e}\n", md.frequency_hz);
        if let Some(z) = md.damping_ratio {
            s += &format!("damping_ratio = {z:e}\n");
        }
        if let Some(t) = &md.mode_type {
            s += &format!("type = \"{t}\"\n");
        }
        if let Some(o) = md.order {
            s += &format!("order = {o}\n");
        }
        if let Some(w) = m.weights.as_ref().and_then(|w| w.get(k)) {
            s += &format!("weight = {w:e}\n");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_with_mass_and_weights_round_trips() {
        let t = "units = \"SI\"\nmass_kg = 2.5\n[[mode]]\nfrequency_hz = 900.0\ntype = \"bending\"\norder = 2\nweight = 0.5\n[[mode]]\nfrequency_hz = 400.0\ntype = \"bending\"\n";
        let m = parse_measurement_toml(t, Path::new("m.toml")).unwrap();
        assert_eq!(m.mass_kg, Some(2.5));
        assert_eq!(m.modes.modes[0].frequency_hz, 400.0);
        assert_eq!(m.weights, Some(vec![1.0, 0.5]));
        let back = parse_measurement_toml(&measurement_toml(&m), Path::new("m.toml")).unwrap();
        assert_eq!(back, m);
        let e = parse_measurement_toml("mass_kg = -1\n[[mode]]\nfrequency_hz = 1.0\n", Path::new("m.toml")).unwrap_err().to_string();
        assert!(e.contains("m.toml") && e.contains("mass_kg"), "{e}");
        let e = parse_measurement_toml("[[mode]]\nfrequency_hz = 1.0\ncolour = 3\n", Path::new("m.toml")).unwrap_err().to_string();
        assert!(e.starts_with("m.toml:3"), "{e}");
    }
}
