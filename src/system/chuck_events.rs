//! What the chuck did in a nonlinear run-up with the contact active (dissertation 7.4.2-7.4.3):
//! when the clamp first let go (a pin lifted off its seat), how much and how fast the tip
//! amplitude jumped (the bit tilting in the chuck until the radial play is used up, which adds
//! the misalignment to the imbalance), the speed drop that followed (Sommerfeld), whether the
//! response locked onto a fixed frequency while 1x kept rising (mode-locking: the bit whirls
//! backwards inside the chuck at Omega - omega_n), and when the chuck closed again.
//!
//! Everything is read from the time histories and the pin timeline of the run, with no
//! knowledge of the model beyond its sensors and orders.

use super::model::SystemModel;
use super::nonlinear::NonlinearResult;
use serde::Serialize;

/// Revolutions over which a jump of the tip amplitude is measured.
pub const JUMP_REVS: usize = 8;

/// A response line that stays at one frequency while the 1x order moves on.
#[derive(Debug, Clone, Serialize)]
pub struct ModeLock {
    /// Sensor analysed (an absolute one if the model has it at the tip).
    pub sensor: String,
    /// Mean frequency of the locked line (Hz).
    pub frequency_hz: f64,
    /// Its relative spread (max - min) / mean over the locked span.
    pub frequency_spread: f64,
    /// Reference speed where the lock starts and ends (rpm).
    pub from_rpm: f64,
    /// End of the lock (rpm).
    pub to_rpm: f64,
    /// Time span of the lock (s).
    pub from_s: f64,
    /// End of the lock (s).
    pub to_s: f64,
    /// 1x frequency minus the locked frequency at the end of the lock (Hz): the relative
    /// backward whirl of the bit in the chuck, seen as modulation.
    pub modulation_hz_at_end: f64,
    /// Amplitude of the locked line relative to the 1x line, mean over the span.
    pub relative_amplitude: f64,
}

/// Chuck events of one contact set.
#[derive(Debug, Clone, Serialize)]
pub struct ChuckEvents {
    /// Contact set.
    pub name: String,
    /// First time a pin lifted off (s) and the reference speed then (rpm).
    pub first_lift_s: Option<f64>,
    /// Reference speed at the first lift-off (rpm).
    pub first_lift_rpm: Option<f64>,
    /// Tip amplitude (orbit radius of the orbit sensor pair, largest per revolution) before
    /// the jump (mean of the 3 revolutions before it) (m).
    pub amplitude_before_m: Option<f64>,
    /// Largest per-revolution amplitude in the JUMP_REVS revolutions from the jump's start (m).
    pub amplitude_after_m: Option<f64>,
    /// amplitude_after / amplitude_before: the largest growth over JUMP_REVS revolutions in
    /// the 3 s after the first lift-off.
    pub jump_ratio: Option<f64>,
    /// Revolutions from the jump's start until 90 % of it was reached.
    pub jump_revolutions: Option<f64>,
    /// Reference speed where the jump starts (rpm).
    pub jump_at_rpm: Option<f64>,
    /// Largest commanded - actual reference speed in the 1.5 s after the lift-off (rpm).
    pub speed_drop_after_lift_rpm: Option<f64>,
    /// Last time a pin was lifted (s) and the reference speed then (rpm).
    pub last_lift_s: Option<f64>,
    /// Reference speed at the last lift (rpm).
    pub last_lift_rpm: Option<f64>,
    /// The clamp held every pin again before the end of the run (at least 0.2 s before it).
    pub closed_again: bool,
    /// Spans with a pin lifted (s), lifts less than 50 ms apart merged: when the bit tilted
    /// and when the clamp pulled it back.
    pub lifted_spans_s: Vec<[f64; 2]>,
    /// The same spans in reference speed (rpm).
    pub lifted_spans_rpm: Vec<[f64; 2]>,
    /// A mode-locked response line, if one was found.
    pub mode_lock: Option<ModeLock>,
}

/// Per-revolution maximum of r(t) from sample i0 for revolutions of the reference angle.
fn per_revolution_max(r: &[f64], theta: &[f64], i0: usize, revs: isize) -> Vec<(usize, f64)> {
    let tau = std::f64::consts::TAU;
    let mut out = Vec::new();
    if revs >= 0 {
        let mut i = i0;
        for _ in 0..revs {
            let t_end = theta[i] + tau;
            let (mut m, start) = (0.0f64, i);
            while i < r.len() && theta[i] < t_end {
                m = m.max(r[i]);
                i += 1;
            }
            if i >= r.len() {
                break;
            }
            out.push((start, m));
        }
    } else {
        let mut i = i0;
        for _ in 0..(-revs) {
            let t_start = theta[i] - tau;
            let mut m = 0.0f64;
            while i > 0 && theta[i] > t_start {
                m = m.max(r[i]);
                i -= 1;
            }
            if i == 0 {
                break;
            }
            out.push((i, m));
        }
    }
    out
}

/// Find a mode-locked line in `y` (one sensor): spectra of 0.4 s Hann blocks every 0.1 s,
/// zero-padded 8x; in each block the largest peak away (more than 6 %) from every order line
/// and at least 20 % of the 1x amplitude; the longest run of blocks whose peak stays within
/// +-3 % of its running median while 1x rises by at least 8 % past it is the lock.
fn mode_lock(y: &[f64], dt: f64, rpm: &[f64], orders: &[f64], t0: usize, sensor: &str) -> Option<ModeLock> {
    use rustfft::FftPlanner;
    let nb = ((0.4 / dt).round() as usize).max(32);
    let hop = ((0.1 / dt).round() as usize).max(1);
    let nfft = (nb * 8).next_power_of_two();
    let fft = FftPlanner::new().plan_fft_forward(nfft);
    let w: Vec<f64> = (0..nb).map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / (nb - 1) as f64).cos()).collect();
    let df = 1.0 / (nfft as f64 * dt);
    // (time, rpm, 1x Hz, peak Hz or NaN, peak / 1x amplitude)
    let mut blocks: Vec<(f64, f64, f64, f64, f64)> = Vec::new();
    let mut i = t0;
    let mut buf = vec![num_complex::Complex64::new(0.0, 0.0); nfft];
    while i + nb <= y.len() {
        let seg = &y[i..i + nb];
        let mean = seg.iter().sum::<f64>() / nb as f64;
        for (k, b) in buf.iter_mut().enumerate() {
            *b = if k < nb { num_complex::Complex64::new((seg[k] - mean) * w[k], 0.0) } else { num_complex::Complex64::new(0.0, 0.0) };
        }
        fft.process(&mut buf);
        let mag: Vec<f64> = buf[..nfft / 2].iter().map(|c| c.norm()).collect();
        let r = rpm[i + nb / 2];
        let f1 = r / 60.0;
        let amp_at = |f: f64| {
            let (lo, hi) = (((f * 0.97) / df) as usize, ((f * 1.03) / df).ceil() as usize);
            mag[lo.min(mag.len() - 1)..hi.min(mag.len())].iter().copied().fold(0.0f64, f64::max)
        };
        let a1 = amp_at(f1);
        let near_order = |f: f64| orders.iter().any(|&k| k > 0.0 && (f / (k * f1) - 1.0).abs() < 0.06);
        let (mut best, mut bf) = (0.0f64, f64::NAN);
        for k in 2..mag.len() - 1 {
            let f = k as f64 * df;
            if f < 0.3 * f1 || f > 1.5 * f1 {
                continue;
            }
            if mag[k] > mag[k - 1] && mag[k] >= mag[k + 1] && mag[k] > best && !near_order(f) {
                best = mag[k];
                // Parabolic interpolation of the peak.
                let (a, b, c) = (mag[k - 1], mag[k], mag[k + 1]);
                let den = a - 2.0 * b + c;
                let d = if den < 0.0 { (0.5 * (a - c) / den).clamp(-0.5, 0.5) } else { 0.0 };
                bf = (k as f64 + d) * df;
            }
        }
        let rel = if a1 > 0.0 { best / a1 } else { 0.0 };
        blocks.push((i as f64 * dt + 0.5 * nb as f64 * dt, r, f1, if rel >= 0.2 { bf } else { f64::NAN }, rel));
        i += hop;
    }
    // Longest run of blocks whose peak stays within +-3 % of the run's first-half median.
    let mut best: Option<(usize, usize)> = None;
    let mut s = 0;
    while s < blocks.len() {
        if !blocks[s].3.is_finite() {
            s += 1;
            continue;
        }
        let f_ref = blocks[s].3;
        let mut e = s;
        let mut misses = 0;
        let mut j = s + 1;
        while j < blocks.len() {
            let f = blocks[j].3;
            if f.is_finite() && (f / f_ref - 1.0).abs() < 0.03 {
                e = j;
                misses = 0;
            } else {
                misses += 1;
                // One block of the run may lose the line (a beat minimum).
                if misses > 1 {
                    break;
                }
            }
            j += 1;
        }
        if best.map(|(a, b)| e - s > b - a).unwrap_or(e > s) {
            best = Some((s, e));
        }
        s = e.max(s) + 1;
    }
    let (s, e) = best?;
    let span: Vec<&(f64, f64, f64, f64, f64)> = blocks[s..=e].iter().filter(|b| b.3.is_finite()).collect();
    if span.len() < 4 {
        return None;
    }
    let fmean = span.iter().map(|b| b.3).sum::<f64>() / span.len() as f64;
    let (fmin, fmax) = span.iter().fold((f64::MAX, f64::MIN), |a, b| (a.0.min(b.3), a.1.max(b.3)));
    let last = blocks[e];
    // Locked: 1x has moved on past the line by 8 % or more while the line stayed.
    if last.2 < 1.08 * fmean {
        return None;
    }
    Some(ModeLock {
        sensor: sensor.to_string(),
        frequency_hz: fmean,
        frequency_spread: (fmax - fmin) / fmean,
        from_rpm: blocks[s].1,
        to_rpm: last.1,
        from_s: blocks[s].0,
        to_s: last.0,
        modulation_hz_at_end: last.2 - fmean,
        relative_amplitude: span.iter().map(|b| b.4).sum::<f64>() / span.len() as f64,
    })
}

/// The chuck events of every contact set of a nonlinear run (empty without contact).
pub fn chuck_events(model: &SystemModel, res: &NonlinearResult) -> Vec<ChuckEvents> {
    let run = &res.run;
    let dt = run.dt_out;
    let n = run.rpm_ref.len();
    let time_index = |t: f64| ((t / dt).round() as usize).min(n.saturating_sub(1));
    let pair = super::runup::orbit_pair(model);
    let radius: Option<Vec<f64>> = pair.map(|(ix, iy)| run.sensors[ix].iter().zip(&run.sensors[iy]).map(|(x, y)| x.hypot(*y)).collect());
        let lock_sensor = super::runup::absolute_twin(model).or(pair.map(|p| p.1));
    let orders: Vec<f64> = super::runup::orders_per_reference(model).iter().map(|o| o.1).collect();
    let end_t = n.saturating_sub(1) as f64 * dt;
    res.contact
        .iter()
        .map(|h| {
            let first = h.pin_lifted_from_s;
            let last = h.pin_lifted_until_s;
            let mut ev = ChuckEvents {
                name: h.name.clone(),
                first_lift_s: first,
                first_lift_rpm: first.map(|t| run.rpm_ref[time_index(t)]),
                amplitude_before_m: None,
                amplitude_after_m: None,
                jump_ratio: None,
                jump_revolutions: None,
                jump_at_rpm: None,
                speed_drop_after_lift_rpm: None,
                last_lift_s: last,
                last_lift_rpm: last.map(|t| run.rpm_ref[time_index(t)]),
                closed_again: last.map(|t| t < end_t - 0.2).unwrap_or(false) && h.pin_timeline.last().map(|x| x.1 == 0).unwrap_or(true),
                mode_lock: None,
                lifted_spans_s: Vec::new(),
                lifted_spans_rpm: Vec::new(),
            };
            // Spans from the timeline of lifted-pin counts.
            let mut spans: Vec<[f64; 2]> = Vec::new();
            let mut open: Option<f64> = None;
            for &(t, k) in &h.pin_timeline {
                match (open, k > 0) {
                    (None, true) => open = Some(t),
                    (Some(t0), false) => {
                        match spans.last_mut() {
                            Some(l) if t0 - l[1] < 0.05 => l[1] = t,
                            _ => spans.push([t0, t]),
                        }
                        open = None;
                    }
                    _ => {}
                }
            }
            if let Some(t0) = open {
                match spans.last_mut() {
                    Some(l) if t0 - l[1] < 0.05 => l[1] = end_t,
                    _ => spans.push([t0, end_t]),
                }
            }
            ev.lifted_spans_rpm = spans.iter().map(|s| [run.rpm_ref[time_index(s[0])], run.rpm_ref[time_index(s[1])]]).collect();
            ev.lifted_spans_s = spans;
            if let (Some(t1), Some(r)) = (first, &radius) {
                let i1 = time_index(t1);
                // The tilt runs away a little after the first lift-off (the first lifts are
                // brief): the jump is the largest growth of the per-revolution amplitude over
                // JUMP_REVS revolutions within 3 s after it, against the mean of the 3
                // revolutions before the jump starts.
                let revs = per_revolution_max(r, &run.theta_ref, i1, 400);
                let t_lim = t1 + 3.0;
                let revs: Vec<(usize, f64)> = revs.into_iter().take_while(|x| x.0 as f64 * dt <= t_lim).collect();
                let mut best: Option<(usize, f64, f64, f64)> = None; // (start rev, before, after, ratio)
                for k in 3..revs.len().saturating_sub(JUMP_REVS) {
                    let b = revs[k - 3..k].iter().map(|x| x.1).sum::<f64>() / 3.0;
                    let a = revs[k..=k + JUMP_REVS].iter().map(|x| x.1).fold(0.0f64, f64::max);
                    if b > 0.0 && best.map(|x| a / b > x.3).unwrap_or(true) {
                        best = Some((k, b, a, a / b));
                    }
                }
                if let Some((k, b, a, q)) = best {
                    let k90 = revs[k..=k + JUMP_REVS].iter().position(|x| x.1 - b >= 0.9 * (a - b)).unwrap_or(0);
                    ev.amplitude_before_m = Some(b);
                    ev.amplitude_after_m = Some(a);
                    ev.jump_ratio = Some(q);
                    ev.jump_revolutions = Some(k90 as f64 + 1.0);
                    ev.jump_at_rpm = Some(run.rpm_ref[revs[k].0]);
                }
                let i2 = time_index(t1 + 1.5);
                if res.rpm_command.len() == n {
                    ev.speed_drop_after_lift_rpm = Some((i1..=i2).map(|i| res.rpm_command[i] - run.rpm_ref[i]).fold(f64::MIN, f64::max));
                }
                if let Some(ls) = lock_sensor {
                    ev.mode_lock = mode_lock(&run.sensors[ls], dt, &run.rpm_ref, &orders, i1, &model.sensors[ls].name);
                }
            }
            ev
        })
        .collect()
}
