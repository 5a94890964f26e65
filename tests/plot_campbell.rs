//! Campbell diagram and MAC matrix plots: PNGs are written, have the right size, are not blank,
//! and bad input is an error rather than a panic.

use rotorcms::plot::campbell::{
    campbell_rgb, plot_campbell, CampbellBranch, CampbellData, CriticalMark, OrderLine, Whirl, BAND_COLOR,
    CAMPBELL_SIZE,
};
use rotorcms::plot::mac_matrix::plot_mac_matrix;
use std::path::PathBuf;

/// A fresh directory per test under the system temp dir.
fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorcms_plot_campbell_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}

/// Width and height from the PNG header, after checking the signature and IHDR chunk.
fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).expect("read png");
    assert!(b.len() > 1000, "{} is implausibly small: {} bytes", path.display(), b.len());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&b[12..16], b"IHDR", "first chunk is IHDR");
    let w = u32::from_be_bytes([b[16], b[17], b[18], b[19]]);
    let h = u32::from_be_bytes([b[20], b[21], b[22], b[23]]);
    (w, h)
}

/// Jeffcott-like rotor with gyroscopic splitting: forward f0 + a n, backward f0 - a n, and a
/// speed-independent axial mode; 1x critical speeds where f = n / 60.
fn sample(range: (f64, f64)) -> CampbellData {
    let speeds: Vec<f64> = (0..=30).map(|i| i as f64 * 400.0).collect();
    let (f0, a) = (60.0, 0.002);
    let n = speeds.len();
    let fw: Vec<f64> = speeds.iter().map(|s| f0 + a * s).collect();
    let mut bw: Vec<f64> = speeds.iter().map(|s| f0 - a * s).collect();
    bw[7] = f64::NAN; // a speed where the mode was not found
    let ax = vec![140.0; n];
    let damp = |k: f64| -> Vec<f64> { speeds.iter().map(|s| 0.005 + k * s / 12000.0).collect() };
    // 1x crossings: n/60 = f0 +- a n  =>  n = f0 / (1/60 -+ a).
    let n_fw = f0 / (1.0 / 60.0 - a);
    let n_bw = f0 / (1.0 / 60.0 + a);
    CampbellData {
        title: "Campbell diagram (test rotor)".into(),
        speeds_rpm: speeds.clone(),
        branches: vec![
            CampbellBranch { label: "1st bending BW".into(), frequencies_hz: bw, whirl: vec![Whirl::Backward; n], damping_ratio: damp(0.01) },
            CampbellBranch { label: "1st bending FW".into(), frequencies_hz: fw, whirl: vec![Whirl::Forward; n], damping_ratio: damp(0.03) },
            CampbellBranch { label: "axial".into(), frequencies_hz: ax, whirl: vec![Whirl::Mixed; n], damping_ratio: vec![0.001; n] },
        ],
        orders: vec![
            OrderLine { label: "1x shaft".into(), hz_per_rpm: 1.0 / 60.0 },
            OrderLine { label: "2x shaft".into(), hz_per_rpm: 2.0 / 60.0 },
        ],
        critical: vec![
            CriticalMark { order: "1x shaft".into(), rpm: n_bw, frequency_hz: n_bw / 60.0, mode: 0 },
            CriticalMark { order: "1x shaft".into(), rpm: n_fw, frequency_hz: n_fw / 60.0, mode: 1 },
        ],
        speed_range_rpm: Some(range),
        reference: "drive shaft speed".into(),
        f_max_hz: None,
    }
}

fn is_band(p: &[u8]) -> bool {
    p == [BAND_COLOR.0, BAND_COLOR.1, BAND_COLOR.2]
}

/// Columns of an RGB buffer that are mostly operating-range shading (over the middle rows,
/// so the legend and text do not count).
fn band_columns(buf: &[u8]) -> usize {
    let (w, h) = (CAMPBELL_SIZE.0 as usize, CAMPBELL_SIZE.1 as usize);
    let rows = h / 4..h * 3 / 4;
    let need = rows.len() / 2;
    (0..w).filter(|&x| rows.clone().filter(|&y| is_band(&buf[3 * (y * w + x)..3 * (y * w + x) + 3])).count() > need).count()
}

#[test]
fn campbell_png_written_with_expected_size() {
    let d = out_dir("png");
    let p = d.join("campbell.png");
    plot_campbell(&sample((3000.0, 6000.0)), &p).expect("plot");
    assert_eq!(png_size(&p), CAMPBELL_SIZE);
    // No temporary file left next to it.
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
    assert_eq!(left.len(), 1, "{left:?}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn campbell_picture_is_not_blank_and_band_scales() {
    let buf = campbell_rgb(&sample((3000.0, 6000.0))).expect("render");
    let (w, h) = (CAMPBELL_SIZE.0 as usize, CAMPBELL_SIZE.1 as usize);
    assert_eq!(buf.len(), w * h * 3);
    // Interior of the plot area (away from axes, title and colour bar).
    let mut inked = 0usize;
    let mut red = 0usize;
    let mut total = 0usize;
    for y in h / 8..h * 7 / 8 {
        for x in w / 8..w * 3 / 4 {
            let p = &buf[3 * (y * w + x)..3 * (y * w + x) + 3];
            total += 1;
            if p != [255, 255, 255] && !is_band(p) {
                inked += 1;
            }
            if p[0] > 150 && p[1] < 60 && p[2] < 60 {
                red += 1;
            }
        }
    }
    let frac = inked as f64 / total as f64;
    assert!(frac > 0.01, "plot area almost blank: {frac}");
    assert!(frac < 0.6, "plot area mostly filled: {frac}");
    assert!(red > 200, "critical speed circles missing: {red} red pixels");
    // Shaded band: tripling the range width (3000 -> 9000 rpm wide) widens the band about 3x.
    let b1 = band_columns(&buf);
    let b3 = band_columns(&campbell_rgb(&sample((1000.0, 10000.0))).expect("render"));
    assert!(b1 > 50, "band too narrow: {b1} px");
    let ratio = b3 as f64 / b1 as f64;
    assert!((ratio - 3.0).abs() < 0.15, "band width ratio {ratio} ({b3} / {b1})");
    // Without a range there is no shading at all.
    let mut no_band = sample((0.0, 1.0));
    no_band.speed_range_rpm = None;
    assert_eq!(band_columns(&campbell_rgb(&no_band).expect("render")), 0);
}

#[test]
fn campbell_zero_speed_nan_and_fmax_are_fine() {
    let d = out_dir("edge");
    let mut s = sample((0.0, 2000.0));
    s.speeds_rpm = vec![0.0];
    for b in &mut s.branches {
        b.frequencies_hz.truncate(1);
        b.whirl.truncate(1);
        b.damping_ratio.truncate(1);
    }
    s.branches[0].frequencies_hz[0] = f64::NAN;
    s.branches[1].damping_ratio[0] = f64::NAN;
    s.critical.clear();
    s.f_max_hz = Some(100.0);
    let p = d.join("single.png");
    plot_campbell(&s, &p).expect("single zero speed");
    assert_eq!(png_size(&p), CAMPBELL_SIZE);
    let _ = std::fs::remove_dir_all(&d);
}

/// A way to spoil valid Campbell data.
type Mutation = Box<dyn Fn(&mut CampbellData)>;

#[test]
fn campbell_bad_input_is_error() {
    let d = out_dir("bad");
    let p = d.join("bad.png");
    let cases: Vec<(&str, Mutation)> = vec![
        ("no speeds", Box::new(|s| s.speeds_rpm.clear())),
        ("no branches", Box::new(|s| s.branches.clear())),
        ("ragged", Box::new(|s| { s.branches[1].frequencies_hz.pop(); })),
        ("whirl length", Box::new(|s| { s.branches[2].whirl.pop(); })),
        ("damping length", Box::new(|s| s.branches[0].damping_ratio.push(0.1))),
        ("nan speed", Box::new(|s| s.speeds_rpm[3] = f64::NAN)),
        ("all nan", Box::new(|s| s.branches.iter_mut().for_each(|b| b.frequencies_hz.iter_mut().for_each(|f| *f = f64::NAN)))),
        ("mode index", Box::new(|s| s.critical[0].mode = 9)),
        ("fmax", Box::new(|s| s.f_max_hz = Some(-1.0))),
        ("order slope", Box::new(|s| s.orders[0].hz_per_rpm = f64::INFINITY)),
        ("range", Box::new(|s| s.speed_range_rpm = Some((f64::NAN, 1.0)))),
    ];
    for (name, f) in cases {
        let mut s = sample((3000.0, 6000.0));
        f(&mut s);
        let e = plot_campbell(&s, &p).expect_err(name);
        assert!(e.to_string().contains("Campbell"), "{name}: {e}");
        assert!(campbell_rgb(&s).is_err(), "{name}");
        assert!(!p.exists(), "{name}: a PNG was written for bad input");
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn labels(prefix: &str, n: usize) -> Vec<String> {
    (0..n).map(|i| format!("{prefix} {} ({:.1} Hz)", i + 1, 50.0 * (i + 1) as f64)).collect()
}

/// MAC of two slightly different sets of orthogonal modes: near-identity with small crosstalk.
fn mac(n: usize, m: usize) -> Vec<Vec<f64>> {
    (0..n).map(|i| (0..m).map(|j| if i == j { 0.98 - 0.01 * i as f64 } else { 0.02 * ((i + j) % 5) as f64 }).collect()).collect()
}

#[test]
fn mac_png_small_and_large() {
    let d = out_dir("mac");
    let p = d.join("mac_small.png");
    plot_mac_matrix(&mac(6, 5), &labels("FE", 6), &labels("test", 5), "FE mode", "test mode", "MAC FE vs test", &p)
        .expect("small");
    let (w, h) = png_size(&p);
    assert!(w >= 600 && h >= 400 && w < 4000 && h < 4000, "{w}x{h}");
    let q = d.join("mac_large.png");
    plot_mac_matrix(&mac(24, 24), &labels("m", 24), &labels("m", 24), "mode", "mode", "AutoMAC", &q).expect("large");
    let (w2, h2) = png_size(&q);
    assert!(w2 >= 600 && h2 >= 400 && w2 < 4000 && h2 < 4000, "{w2}x{h2}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Name, matrix, row labels, column labels.
type MacCase = (&'static str, Vec<Vec<f64>>, Vec<String>, Vec<String>);

#[test]
fn mac_bad_input_is_error() {
    let d = out_dir("macbad");
    let p = d.join("bad.png");
    let l3 = labels("m", 3);
    let mut ragged = mac(3, 3);
    ragged[1].pop();
    let cases: Vec<MacCase> = vec![
        ("empty", vec![], vec![], vec![]),
        ("empty rows", vec![vec![], vec![]], labels("m", 2), vec![]),
        ("ragged", ragged, l3.clone(), l3.clone()),
        ("row labels", mac(3, 3), labels("m", 2), l3.clone()),
        ("col labels", mac(3, 3), l3.clone(), labels("m", 4)),
    ];
    for (name, m, r, c) in cases {
        let e = plot_mac_matrix(&m, &r, &c, "a", "b", "t", &p).expect_err(name);
        assert!(e.to_string().contains("MAC"), "{name}: {e}");
        assert!(!p.exists(), "{name}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
