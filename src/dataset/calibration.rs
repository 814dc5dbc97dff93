//! Statistics that compare depth frames from real Kinect/Xtion-class sensors with the
//! synthetic ones: hole fraction, hole shapes, quantization steps and noise. They are
//! what the sensor model was calibrated against (`mmcgan dataset sensor-stats`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::sensor::XtionModel;
use crate::depth::DepthImage;
use crate::error::DepthError;

/// The statistics of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameStats {
    /// Share of pixels without data.
    pub invalid_fraction: f64,
    /// Connected hole regions (4-connected) per megapixel.
    pub holes_per_mpx: f64,
    /// Median and 90th percentile of hole region sizes, px.
    pub hole_median_px: f64,
    pub hole_p90_px: f64,
    /// Share of hole pixels in regions of at least 64 px (blobs, not speckle).
    pub blob_share: f64,
    /// Share of hole pixels in regions whose valid border spans a depth edge (> 10 %):
    /// shadows and edge drop-outs.
    pub edge_hole_share: f64,
    /// Median depth step between neighbouring distinct values, divided by z^2, mm/m^2
    /// (disparity quantization makes it constant); NaN where too few values.
    pub quant_mm_per_m2: f64,
    /// Median residual of local plane fits in 5x5 windows at 0.5-1.5 m and 1.5-3 m, mm.
    pub plane_rms_near_mm: f64,
    pub plane_rms_far_mm: f64,
    /// Median valid depth, m.
    pub median_depth_m: f64,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Computes the statistics of one frame.
pub fn frame_stats(img: &DepthImage) -> FrameStats {
    let (w, h) = (img.width as usize, img.height as usize);
    let d = &img.data;
    let n = w * h;
    let invalid = d.iter().filter(|x| **x == 0).count();

    // Hole regions by flood fill.
    let mut label = vec![u32::MAX; n];
    let mut sizes: Vec<f64> = Vec::new();
    let (mut blob_px, mut edge_px) = (0usize, 0usize);
    let mut stack = Vec::new();
    for start in 0..n {
        if d[start] != 0 || label[start] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let (mut size, mut bmin, mut bmax) = (0usize, u16::MAX, 0u16);
        label[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if d[j] == 0 {
                    if label[j] == u32::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                } else {
                    bmin = bmin.min(d[j]);
                    bmax = bmax.max(d[j]);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        sizes.push(size as f64);
        if size >= 64 {
            blob_px += size;
        }
        if bmax > 0 && f64::from(bmax) > 1.1 * f64::from(bmin) {
            edge_px += size;
        }
    }
    let holes = sizes.len();
    let mut s2 = sizes.clone();

    // Quantization: distinct values in 250 mm bins.
    let mut present = vec![false; 65536];
    for &v in d {
        present[v as usize] = true;
    }
    let mut ratios = Vec::new();
    let mut lo = 1000usize;
    while lo < 4000 {
        let hi = lo + 250;
        let vals: Vec<usize> = (lo..hi).filter(|v| present[*v]).collect();
        if vals.len() >= 5 {
            let mut gaps: Vec<f64> = vals.windows(2).map(|p| (p[1] - p[0]) as f64).collect();
            let zc = (lo + hi) as f64 / 2000.0;
            ratios.push(median(&mut gaps) / (zc * zc));
        }
        lo = hi;
    }

    // Noise: plane fits in 5x5 windows that are all valid and free of edges.
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for y0 in (0..h.saturating_sub(5)).step_by(5) {
        for x0 in (0..w.saturating_sub(5)).step_by(5) {
            let mut pts = [(0.0f64, 0.0f64, 0.0f64); 25];
            let mut ok = true;
            let (mut zmin, mut zmax) = (f64::INFINITY, 0.0f64);
            for dy in 0..5 {
                for dx in 0..5 {
                    let v = d[(y0 + dy) * w + x0 + dx];
                    if v == 0 {
                        ok = false;
                    }
                    let z = f64::from(v);
                    zmin = zmin.min(z);
                    zmax = zmax.max(z);
                    pts[dy * 5 + dx] = (dx as f64 - 2.0, dy as f64 - 2.0, z);
                }
            }
            if !ok || zmax > zmin * 1.03 {
                continue;
            }
            // Least squares z = a + b x + c y on a centred symmetric grid: the normal
            // equations decouple.
            let a = pts.iter().map(|p| p.2).sum::<f64>() / 25.0;
            let b = pts.iter().map(|p| p.0 * p.2).sum::<f64>() / 50.0;
            let c = pts.iter().map(|p| p.1 * p.2).sum::<f64>() / 50.0;
            let rms = (pts
                .iter()
                .map(|p| (p.2 - a - b * p.0 - c * p.1).powi(2))
                .sum::<f64>()
                / 22.0)
                .sqrt();
            let zm = a / 1000.0;
            if (0.5..1.5).contains(&zm) {
                near.push(rms);
            } else if (1.5..3.0).contains(&zm) {
                far.push(rms);
            }
        }
    }
    let mut depths: Vec<f64> = d
        .iter()
        .filter(|v| **v > 0)
        .step_by(7)
        .map(|v| f64::from(*v) / 1000.0)
        .collect();
    FrameStats {
        invalid_fraction: invalid as f64 / n as f64,
        holes_per_mpx: holes as f64 / (n as f64 / 1e6),
        hole_median_px: median(&mut sizes),
        hole_p90_px: percentile(&mut s2, 0.9),
        blob_share: if invalid > 0 {
            blob_px as f64 / invalid as f64
        } else {
            0.0
        },
        edge_hole_share: if invalid > 0 {
            edge_px as f64 / invalid as f64
        } else {
            0.0
        },
        quant_mm_per_m2: median(&mut ratios),
        plane_rms_near_mm: median(&mut near),
        plane_rms_far_mm: median(&mut far),
        median_depth_m: median(&mut depths),
    }
}

/// A real reference frame and how it was decoded.
#[derive(Debug, Clone)]
pub struct RealFrame {
    pub name: String,
    pub path: PathBuf,
    pub image: DepthImage,
    /// Whether its values are the sensor's own (quantization meaningful) rather than
    /// resampled or in-filled.
    pub raw_values: bool,
}

/// Reads a 16-bit binary PGM whose samples are stored little-endian (as the Open3D
/// NYU test frame is).
fn read_pgm_le(path: &Path) -> Result<(u32, u32, Vec<u16>), String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 && i < bytes.len() {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i < bytes.len() && bytes[i] == b'#' {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(String::from_utf8_lossy(&bytes[start..i]).into_owned());
    }
    i += 1; // the single whitespace after maxval
    if fields.len() < 4 || fields[0] != "P5" {
        return Err("not a binary PGM".into());
    }
    let w: u32 = fields[1].parse().map_err(|_| "bad width")?;
    let h: u32 = fields[2].parse().map_err(|_| "bad height")?;
    let need = (w * h * 2) as usize;
    let data = bytes.get(i..i + need).ok_or("truncated PGM")?;
    Ok((
        w,
        h,
        data.chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect(),
    ))
}

/// Loads the depth frames of ../shared/data/depth-reference that come from
/// structured-light sensors, converted to millimetres as its README describes.
pub fn load_reference(dir: &Path) -> Result<Vec<RealFrame>, DepthError> {
    let mut out = Vec::new();
    let png = |rel: &str| -> Option<Result<DepthImage, DepthError>> {
        let p = dir.join(rel);
        p.is_file().then(|| DepthImage::read_png(&p))
    };
    for (name, rel, raw) in [
        ("pcl office1", "pcl_kinect/office1_depth_mm.png", true),
        (
            "pcl floor+laptop",
            "pcl_kinect/frame_20121214T142255.814212_depth_mm.png",
            true,
        ),
        (
            "pcl objects on floor",
            "pcl_kinect/milk_cartoon_all_small_clorox_depth_mm.png",
            true,
        ),
        (
            "nyu dining room (raw)",
            "nyu_dining_room/rawdepth.png",
            false,
        ),
    ] {
        if let Some(img) = png(rel) {
            out.push(RealFrame {
                name: name.into(),
                path: dir.join(rel),
                image: img?,
                raw_values: raw,
            });
        }
    }
    if let Some(img) = png("open3d_testdata/TUM_depth.png") {
        let mut img = img?;
        // TUM stores 1/5000 m.
        for v in img.data.iter_mut() {
            *v = ((f64::from(*v) / 5.0).round()) as u16;
        }
        out.push(RealFrame {
            name: "tum office desk".into(),
            path: dir.join("open3d_testdata/TUM_depth.png"),
            image: img,
            raw_values: true,
        });
    }
    if let Some(img) = png("open3d_testdata/SUN_depth.png") {
        let mut img = img?;
        // SUN RGB-D rotates the bits: mm = (d >> 3) | (d << 13).
        for v in img.data.iter_mut() {
            *v = v.rotate_right(3);
        }
        out.push(RealFrame {
            name: "sun corridor".into(),
            path: dir.join("open3d_testdata/SUN_depth.png"),
            image: img,
            raw_values: true,
        });
    }
    let pgm = dir.join("open3d_testdata/NYU_depth.pgm");
    if pgm.is_file()
        && let Ok((w, h, raw)) = read_pgm_le(&pgm)
    {
        // Kinect raw disparity: m = 351.3 / (1092.5 - raw), raw >= 2047 invalid.
        let data = raw
            .iter()
            .map(|&r| {
                if r >= 2047 || f64::from(r) >= 1092.0 {
                    0
                } else {
                    let m = 351.3 / (1092.5 - f64::from(r));
                    if (0.3..10.0).contains(&m) {
                        (m * 1000.0).round() as u16
                    } else {
                        0
                    }
                }
            })
            .collect();
        out.push(RealFrame {
            name: "nyu basement (disparity)".into(),
            path: pgm,
            image: DepthImage::new(w, h, data)?,
            raw_values: true,
        });
    }
    Ok(out)
}

/// The statistics of the reference frames, by name. Resampled frames say nothing of
/// quantization, so theirs is NaN (left out of medians).
pub fn reference_stats(frames: &[RealFrame]) -> Vec<(String, FrameStats)> {
    frames
        .iter()
        .map(|f| {
            let mut s = frame_stats(&f.image);
            if !f.raw_values {
                s.quant_mm_per_m2 = f64::NAN;
            }
            (f.name.clone(), s)
        })
        .collect()
}

/// Median of one statistic over frames, with its range.
pub fn summary(stats: &[FrameStats], f: impl Fn(&FrameStats) -> f64) -> (f64, f64, f64) {
    let mut v: Vec<f64> = stats.iter().map(f).filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let m = median(&mut v);
    (m, v[0], v[v.len() - 1])
}

type Getter = fn(&FrameStats) -> f64;

/// The statistics compared, with their names.
pub const COMPARED: [(&str, Getter); 9] = [
    ("invalid fraction", |s| s.invalid_fraction),
    ("hole regions per Mpx", |s| s.holes_per_mpx),
    ("hole median size (px)", |s| s.hole_median_px),
    ("hole p90 size (px)", |s| s.hole_p90_px),
    ("share of holes in blobs >= 64 px", |s| s.blob_share),
    ("share of holes at depth edges", |s| s.edge_hole_share),
    ("quantization step / z^2 (mm/m^2)", |s| s.quant_mm_per_m2),
    ("plane-fit rms 0.5-1.5 m (mm)", |s| s.plane_rms_near_mm),
    ("plane-fit rms 1.5-3 m (mm)", |s| s.plane_rms_far_mm),
];

/// Side-by-side table of real and synthetic statistics (medians and ranges).
pub fn comparison_table(real: &[FrameStats], synth: &[FrameStats]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<36} {:>26} {:>26}",
        "statistic",
        format!("real (n={})", real.len()),
        format!("synthetic (n={})", synth.len())
    );
    for (name, f) in COMPARED {
        let (rm, rl, rh) = summary(real, f);
        let (sm, sl, sh) = summary(synth, f);
        let cell = |m: f64, l: f64, h: f64| format!("{m:.3} [{l:.3}, {h:.3}]");
        let _ = writeln!(
            s,
            "{name:<36} {:>26} {:>26}",
            cell(rm, rl, rh),
            cell(sm, sl, sh)
        );
    }
    s
}

/// Per-frame table of the real frames.
pub fn frames_table(frames: &[(String, FrameStats)]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<26} {:>7} {:>8} {:>7} {:>6} {:>6} {:>7} {:>7} {:>7} {:>6}",
        "frame",
        "invalid",
        "holes/M",
        "median",
        "blobs",
        "edges",
        "quant",
        "rms<1.5",
        "rms>1.5",
        "z med"
    );
    for (name, f) in frames {
        let _ = writeln!(
            s,
            "{name:<26} {:>7.3} {:>8.0} {:>7.0} {:>6.2} {:>6.2} {:>7.2} {:>7.2} {:>7.2} {:>6.2}",
            f.invalid_fraction,
            f.holes_per_mpx,
            f.hole_median_px,
            f.blob_share,
            f.edge_hole_share,
            f.quant_mm_per_m2,
            f.plane_rms_near_mm,
            f.plane_rms_far_mm,
            f.median_depth_m
        );
    }
    s
}

/// The statistics the hole and noise parameters are fitted to, with weights. The
/// invalid fraction weighs less: the real frames are whole rooms with far walls and
/// windows, ours close-ups of furniture, so part of the difference is the scene.
/// Quantization is not fitted: it is the sensor's 1/8 px disparity step, which the
/// real frames confirm.
const FIT_TERMS: [(Getter, f64); 8] = [
    (|s| s.invalid_fraction, 0.5),
    (|s| s.holes_per_mpx, 1.0),
    (|s| s.hole_median_px, 1.0),
    (|s| s.hole_p90_px, 1.0),
    (|s| 1.0 - s.blob_share, 0.5),
    (|s| 1.0 - s.edge_hole_share, 0.5),
    (|s| s.plane_rms_near_mm, 1.0),
    (|s| s.plane_rms_far_mm, 1.0),
];

/// Weighted sum of squared log ratios of synthetic to real medians.
pub fn fit_loss(real: &[FrameStats], synth: &[FrameStats]) -> f64 {
    FIT_TERMS
        .iter()
        .map(|(f, w)| {
            let (r, s) = (summary(real, f).0.max(1e-4), summary(synth, f).0.max(1e-4));
            w * (s / r).ln().powi(2)
        })
        .sum()
}

/// One step of the fit: the parameters tried and the loss they gave.
#[derive(Debug, Clone, Serialize)]
pub struct FitStep {
    pub parameter: &'static str,
    pub value: f64,
    pub loss: f64,
}

type Knob = (&'static str, fn(&mut XtionModel, f64), &'static [f64]);

/// The parameters of the hole and noise model and the values the fit tries.
const KNOBS: [Knob; 7] = [
    (
        "blob_fraction",
        |m, v| m.blob_fraction = v,
        &[0.0, 0.0005, 0.001, 0.002, 0.004, 0.008, 0.016],
    ),
    (
        "edge_blob_fraction",
        |m, v| m.edge_blob_fraction = v,
        &[0.25, 0.4, 0.55, 0.7, 0.85, 0.95],
    ),
    (
        "blob_scale_px",
        |m, v| m.blob_scale_px = v,
        &[8.0, 12.0, 16.0, 20.0, 28.0],
    ),
    (
        "edge_band_px",
        |m, v| m.edge_band_px = v as u32,
        &[2.0, 3.0, 4.0, 6.0, 8.0],
    ),
    (
        "edge_speckle",
        |m, v| m.edge_speckle = v,
        &[0.0, 0.02, 0.05, 0.1, 0.2],
    ),
    (
        "axial_a_m",
        |m, v| m.axial_a_m = v,
        &[0.0008, 0.0012, 0.0016, 0.002],
    ),
    (
        "axial_b_per_m",
        |m, v| m.axial_b_per_m = v,
        &[0.0015, 0.0019, 0.0024, 0.003, 0.0036],
    ),
];

/// Fits the hole and noise parameters of `start` to the real statistics by coordinate descent
/// over a small grid per parameter; `render` gives the statistics of synthetic frames
/// for a model. Deterministic for a deterministic `render`.
pub fn fit_sensor(
    real: &[FrameStats],
    start: XtionModel,
    rounds: usize,
    render: impl Fn(&XtionModel) -> Vec<FrameStats>,
) -> (XtionModel, f64, Vec<FitStep>) {
    let mut best = start;
    let mut best_loss = fit_loss(real, &render(&best));
    let mut log = vec![FitStep {
        parameter: "start",
        value: f64::NAN,
        loss: best_loss,
    }];
    for _ in 0..rounds {
        for (name, set, values) in KNOBS {
            for &v in values {
                let mut m = best;
                set(&mut m, v);
                if m == best {
                    continue;
                }
                let loss = fit_loss(real, &render(&m));
                log.push(FitStep {
                    parameter: name,
                    value: v,
                    loss,
                });
                if loss < best_loss {
                    best = m;
                    best_loss = loss;
                }
            }
        }
    }
    (best, best_loss, log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_synthetic_pattern() {
        // A plane at 1 m with one 10x10 hole and one single-pixel hole.
        let (w, h) = (64u32, 48u32);
        let mut data = vec![1000u16; (w * h) as usize];
        for y in 10..20 {
            for x in 10..20 {
                data[(y * w + x) as usize] = 0;
            }
        }
        data[(40 * w + 40) as usize] = 0;
        let s = frame_stats(&DepthImage::new(w, h, data).expect("size"));
        assert!((s.invalid_fraction - 101.0 / 3072.0).abs() < 1e-12);
        assert!((s.hole_p90_px - 100.0).abs() < 1e-9);
        assert!((s.blob_share - 100.0 / 101.0).abs() < 1e-9);
        assert_eq!(s.edge_hole_share, 0.0, "a flat border is no depth edge");
        assert!(s.plane_rms_near_mm < 1e-9);
        assert!((s.median_depth_m - 1.0).abs() < 1e-12);
    }
}
