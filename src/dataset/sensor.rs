//! The Asus Xtion Pro Live depth sensor model: turns ideal ray-cast geometry into the
//! 16UC1 frame the HSR publishes.
//!
//! Effects, in the order applied per pixel:
//! 1. lateral jitter: each ray leaves through a randomly shifted sub-pixel position
//!    (Nguyen et al. 2012: sigma_L = 0.8 px + 0.035 theta / (pi/2 - theta) px), which
//!    makes object edges ragged;
//! 2. working range: nothing nearer than `z_min` or farther than `z_max`;
//! 3. projector shadow: points the projector (75 mm to the camera's right) cannot see
//!    carry no pattern, so foreground edges get an invalid band on their left;
//! 4. incidence: grazing surfaces return no pattern;
//! 5. materials: dark surfaces absorb, specular ones saturate near normal incidence and
//!    are patchy, transparent ones drop out or show what lies behind;
//! 6. blob holes: smooth random blobs of missing data, denser near depth edges (the
//!    black blobs the paper describes), and single lost pixels along edges;
//! 7. axial noise in Nguyen et al.'s form (2012: sigma_z = a + b (z - 0.4)^2 plus an
//!    incidence term; they report a = 1.2 mm, b = 1.9 mm/m^2, the fit to the real
//!    frames gives 1.2 mm and 3.0 mm/m^2), part per pixel and part spatially correlated;
//! 8. disparity quantization: the sensor measures disparity in 1/8 px steps, so depth
//!    comes in steps of z^2 q / (f b), about 2.8 mm at 1 m and 11 mm at 2 m.
//!
//! Parameters are calibrated against the real frames in ../shared/data/depth-reference
//! (see `calibration`): the quantization step, the hole fraction and the noise.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::catalog::{Catalog, Material};
use super::render::{Renderer, Row};
use super::scene::Scene;
use crate::depth::DepthImage;
use crate::geometry::Intrinsics;
use crate::rng::{Rng, derive_seed};

/// Sensor model parameters, stored in every data set manifest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct XtionModel {
    pub intrinsics: Intrinsics,
    /// Projector-camera baseline, m.
    pub baseline_m: f64,
    /// Disparity quantization step, px (1/8 on Kinect-class sensors).
    pub disparity_step_px: f64,
    pub z_min_m: f64,
    pub z_max_m: f64,
    /// sigma_z = a + b (z - z0)^2 m (Nguyen et al. 2012).
    pub axial_a_m: f64,
    pub axial_b_per_m: f64,
    pub axial_z0_m: f64,
    /// Share of the axial variance that is spatially correlated (over ~`blob_scale_px`/3).
    pub axial_correlated_share: f64,
    /// sigma_L = c + d theta / (pi/2 - theta) px.
    pub lateral_c_px: f64,
    pub lateral_d_px: f64,
    /// Surfaces seen at more than this incidence (deg) start to drop out...
    pub grazing_start_deg: f64,
    /// ...and all do beyond this one.
    pub grazing_end_deg: f64,
    pub dark_dropout: f64,
    pub specular_dropout_normal: f64,
    pub specular_dropout_oblique: f64,
    pub transparent_dropout: f64,
    pub transparent_see_through: f64,
    /// Share of pixels lost in random blobs away from edges.
    pub blob_fraction: f64,
    /// Extra blob probability within `edge_band_px` of a depth edge.
    pub edge_blob_fraction: f64,
    pub edge_band_px: u32,
    /// Typical blob diameter, px.
    pub blob_scale_px: f64,
    /// Size of the patches in which materials and grazing surfaces drop out, px.
    pub patch_scale_px: f64,
    /// Probability that a single pixel within `edge_band_px` of an edge is lost.
    pub edge_speckle: f64,
}

impl XtionModel {
    /// Calibrated defaults. Optics, baseline and the 1/8 px disparity step are the
    /// sensor's (the real frames confirm the step); the noise follows Nguyen et al.'s
    /// form with its two coefficients, and the hole parameters (`blob_fraction` to
    /// `edge_speckle`), fitted by `mmcgan dataset calibrate --samples 32 --rounds 2` to
    /// the real reference frames (the fit keeps Nguyen's 1.2 mm and raises the growth
    /// from 1.9 to 3.0 mm/m^2: those frames are noisier at range). `mmcgan dataset sensor-stats` prints the
    /// comparison.
    pub const CALIBRATED: XtionModel = XtionModel {
        intrinsics: Intrinsics::XTION,
        baseline_m: 0.075,
        disparity_step_px: 0.125,
        z_min_m: 0.45,
        z_max_m: 6.0,
        axial_a_m: 0.0012,
        axial_b_per_m: 0.003,
        axial_z0_m: 0.4,
        axial_correlated_share: 0.5,
        lateral_c_px: 0.8,
        lateral_d_px: 0.035,
        grazing_start_deg: 75.0,
        grazing_end_deg: 87.0,
        dark_dropout: 0.85,
        specular_dropout_normal: 0.8,
        specular_dropout_oblique: 0.25,
        transparent_dropout: 0.45,
        transparent_see_through: 0.35,
        blob_fraction: 0.0005,
        edge_blob_fraction: 0.85,
        edge_band_px: 3,
        blob_scale_px: 8.0,
        patch_scale_px: 10.0,
        edge_speckle: 0.02,
    };

    /// The same optics without the sensor's faults: no depth noise, jitter or
    /// disparity quantization, no material, grazing or blob dropout. Projector
    /// shadows and the range limits stay (they are geometry). For ablations: how much
    /// of a measurement's error is the sensor's (`dataset synth --sensor ideal`).
    pub const IDEAL: XtionModel = XtionModel {
        disparity_step_px: 1e-6,
        axial_a_m: 0.0,
        axial_b_per_m: 0.0,
        axial_correlated_share: 0.0,
        lateral_c_px: 0.0,
        lateral_d_px: 0.0,
        grazing_start_deg: 90.0,
        grazing_end_deg: 91.0,
        dark_dropout: 0.0,
        specular_dropout_normal: 0.0,
        specular_dropout_oblique: 0.0,
        transparent_dropout: 0.0,
        transparent_see_through: 0.0,
        blob_fraction: 0.0,
        edge_blob_fraction: 0.0,
        edge_speckle: 0.0,
        ..XtionModel::CALIBRATED
    };

    /// A sensor model by name: `calibrated` or `ideal`.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "calibrated" => Some(Self::CALIBRATED),
            "ideal" => Some(Self::IDEAL),
            _ => None,
        }
    }

    /// Axial standard deviation (m) at depth z and incidence theta (rad).
    pub fn axial_sigma(&self, z: f64, theta: f64) -> f64 {
        let t = theta.min(1.45);
        let angle =
            0.0001 / z.max(0.1).sqrt() * t * t / ((std::f64::consts::FRAC_PI_2 - t).powi(2));
        self.axial_a_m + self.axial_b_per_m * (z - self.axial_z0_m).powi(2) + angle
    }

    pub fn lateral_sigma_px(&self, theta: f64) -> f64 {
        let t = theta.min(1.45);
        self.lateral_c_px + self.lateral_d_px * t / (std::f64::consts::FRAC_PI_2 - t)
    }

    /// Depth after disparity quantization, m.
    pub fn quantize(&self, z: f64) -> f64 {
        let fb = self.intrinsics.fx * self.baseline_m;
        let d = fb / z;
        let dq = (d / self.disparity_step_px).round() * self.disparity_step_px;
        if dq <= 0.0 { f64::INFINITY } else { fb / dq }
    }

    /// Depth step between neighbouring quantization levels at depth z, m.
    pub fn quantization_step(&self, z: f64) -> f64 {
        z * z * self.disparity_step_px / (self.intrinsics.fx * self.baseline_m)
    }
}

/// The noise lattice value at (i, j): one multiply-xorshift finaliser, because this
/// runs several times for every pixel and must cost nanoseconds.
fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let mut h = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h = (h ^ (h >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 29)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn smoothstep(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Smooth value noise in [0, 1]: a hashed lattice with smoothstep interpolation.
pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (ix, iy) = (xf as i64, yf as i64);
    let (sx, sy) = (smoothstep(x - xf), smoothstep(y - yf));
    let l = |i, j| lattice(seed, i, j);
    let a = l(ix, iy) + sx * (l(ix + 1, iy) - l(ix, iy));
    let b = l(ix, iy + 1) + sx * (l(ix + 1, iy + 1) - l(ix, iy + 1));
    a + sy * (b - a)
}

/// [`value_noise`] over one image at a fixed scale, with the lattice tabulated once:
/// the same values, without hashing per pixel.
struct NoiseGrid {
    cols: usize,
    vals: Vec<f64>,
    /// Lattice cell and smoothstep weight of every pixel column and row: they depend
    /// on one coordinate each, so they are computed once, not per pixel.
    col_w: Vec<(usize, f64)>,
    row_w: Vec<(usize, f64)>,
}

impl NoiseGrid {
    fn new(seed: u64, scale: f64, width: usize, height: usize) -> Self {
        let cols = (width as f64 / scale).ceil() as usize + 2;
        let rows = (height as f64 / scale).ceil() as usize + 2;
        let mut vals = Vec::with_capacity(cols * rows);
        for j in 0..rows {
            for i in 0..cols {
                vals.push(lattice(seed, i as i64, j as i64));
            }
        }
        let weights = |n: usize| -> Vec<(usize, f64)> {
            (0..n)
                .map(|p| {
                    let x = p as f64 / scale;
                    let xf = x.floor();
                    (xf as usize, smoothstep(x - xf))
                })
                .collect()
        };
        Self {
            cols,
            vals,
            col_w: weights(width),
            row_w: weights(height),
        }
    }

    /// Noise at integer pixel (u, v) inside the image: `value_noise(seed, u / scale,
    /// v / scale)` from tables.
    fn at_px(&self, u: usize, v: usize) -> f64 {
        let ((i, sx), (j, sy)) = (self.col_w[u], self.row_w[v]);
        let l = |i: usize, j: usize| self.vals[j * self.cols + i];
        let a = l(i, j) + sx * (l(i + 1, j) - l(i, j));
        let b = l(i, j + 1) + sx * (l(i + 1, j + 1) - l(i, j + 1));
        a + sy * (b - a)
    }
}

/// Two octaves of value noise: irregular, smooth blobs where it is high.
fn blob_field(seed: u64, x: f64, y: f64, scale: f64) -> f64 {
    0.7 * value_noise(seed, x / scale, y / scale)
        + 0.3 * value_noise(seed ^ 0x5EED, x * 2.3 / scale, y * 2.3 / scale)
}

/// The level the blob field exceeds on a share `p` of the image plane. The field's
/// distribution does not depend on its seed or scale, so one sorted sample of it
/// (fixed seed, computed once) serves as its quantile function.
fn blob_threshold(p: f64) -> f64 {
    static SORTED: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let sorted = SORTED.get_or_init(|| {
        let mut v: Vec<f64> = (0..40_000)
            .map(|i| {
                blob_field(
                    0x000B_10B5,
                    f64::from(i % 200) * 3.7,
                    f64::from(i / 200) * 3.7,
                    1.0,
                )
            })
            .collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v
    });
    if p <= 0.0 {
        return f64::INFINITY;
    }
    let q = (1.0 - p).clamp(0.0, 1.0);
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Per-pixel facts of the ideal render, before the noise of the depth values.
struct Ideal {
    z: f32,
    theta: f32,
}

/// Renders a scene and passes it through the sensor model: the frame the Xtion would
/// publish, in millimetres. Rows are processed in parallel, each with its own random
/// stream, so the result does not depend on the thread count.
pub fn capture(cat: &Catalog, scene: &Scene, model: &XtionModel, seed: u64) -> DepthImage {
    let k = model.intrinsics;
    let r = Renderer::new(cat, scene, k, model.baseline_m);
    let (w, h) = (k.width as usize, k.height as usize);
    let blob_seed = derive_seed(seed, &[0xB10B]);
    let corr_seed = derive_seed(seed, &[0xC022]);
    let blob1 = NoiseGrid::new(blob_seed, model.blob_scale_px, w, h);
    let blob2 = NoiseGrid::new(blob_seed ^ 0x5EED, model.blob_scale_px / 2.3, w, h);
    let corr_grid = NoiseGrid::new(corr_seed, 5.0, w, h);
    let mat_seed = derive_seed(seed, &[0x3A7]);

    // Pass 1: geometry through jittered rays, range, shadow, incidence and materials.
    let ideal: Vec<Option<Ideal>> = (0..h)
        .into_par_iter()
        .flat_map_iter(|v| {
            let mut rng = Rng::for_stream(seed, &[1, v as u64]);
            let r = &r;
            let row = r.row(v as f64);
            (0..w)
                .map(move |u| pixel(r, &row, model, u as f64, v as f64, &mut rng, mat_seed))
                .collect::<Vec<_>>()
        })
        .collect();

    // Depth edges: a jump of more than 3 % to a neighbour, or a neighbour without data.
    // Creases (floor meets wall, box stands on table) are continuous in depth and give
    // the sensor no trouble, so they are no edges.
    let edge: Vec<bool> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (u, v) = (i % w, i / w);
            let Some(p) = &ideal[i] else { return false };
            let mut e = false;
            for (du, dv) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (uu, vv) = (u as i64 + du, v as i64 + dv);
                if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                    continue;
                }
                match &ideal[vv as usize * w + uu as usize] {
                    None => e = true,
                    Some(q) => e |= (q.z - p.z).abs() > 0.03 * p.z,
                }
            }
            e
        })
        .collect();
    let near_edge = crate::depth::dilate(&edge, w, h, model.edge_band_px as usize);

    // Pass 2: blobs, axial noise, quantization.
    let plain_threshold = blob_threshold(model.blob_fraction);
    let edge_threshold = blob_threshold(model.blob_fraction + model.edge_blob_fraction);
    let data: Vec<u16> = (0..h)
        .into_par_iter()
        .flat_map_iter(|v| {
            let mut rng = Rng::for_stream(seed, &[2, v as u64]);
            let ideal = &ideal;
            let near_edge = &near_edge;
            let (blob1, blob2, corr_grid) = (&blob1, &blob2, &corr_grid);
            (0..w)
                .map(move |u| {
                    let i = v * w + u;
                    let p = ideal[i].as_ref()?;
                    let blob = 0.7 * blob1.at_px(u, v) + 0.3 * blob2.at_px(u, v);
                    let threshold = if near_edge[i] {
                        edge_threshold
                    } else {
                        plain_threshold
                    };
                    if blob > threshold {
                        return None;
                    }
                    // Single lost pixels along edges, where the pattern is ambiguous.
                    if near_edge[i] && rng.chance(model.edge_speckle) {
                        return None;
                    }
                    let (pz, theta) = (f64::from(p.z), f64::from(p.theta));
                    let sigma = model.axial_sigma(pz, theta);
                    let c = model.axial_correlated_share;
                    let corr = 2.0 * corr_grid.at_px(u, v) - 1.0;
                    // A uniform on [-1, 1] has variance 1/3; scale it to unit variance.
                    let n = (1.0 - c).sqrt() * rng.normal() + c.sqrt() * corr * 3f64.sqrt();
                    let z = model.quantize(pz + sigma * n);
                    if !(model.z_min_m..=model.z_max_m).contains(&z) {
                        return None;
                    }
                    Some((z * 1000.0).round().clamp(1.0, 65535.0) as u16)
                })
                .map(|d| d.unwrap_or(0))
                .collect::<Vec<_>>()
        })
        .collect();
    DepthImage {
        width: k.width,
        height: k.height,
        data,
    }
}

/// One pixel's ray with the geometric and material effects; None = no data.
fn pixel(
    r: &Renderer,
    row: &Row,
    m: &XtionModel,
    u: f64,
    v: f64,
    rng: &mut Rng,
    mat_seed: u64,
) -> Option<Ideal> {
    // Nguyen's lateral sigma grows with incidence, but the incidence is only known
    // after the cast; the constant term is used for the ray and the rest of the edge
    // raggedness comes from the edge blobs.
    // A triangular variate (sum of two uniforms) with the same variance stands in for
    // the normal: the shape of a sub-pixel jitter does not show, its cost per pixel does.
    let sl = 0.5 * m.lateral_c_px * 6f64.sqrt();
    let ju = u + sl * (rng.uniform() + rng.uniform() - 1.0);
    let jv = v + sl * (rng.uniform() + rng.uniform() - 1.0);
    let mut hit = r.cast_among(row.camera(), ju, jv, None)?;
    let ray = r.camera.pixel_ray(&r.k, ju, jv).normalize();
    let mut theta = fast_acos(-ray.dot(&hit.normal));
    if !(m.z_min_m..=m.z_max_m).contains(&hit.z) {
        return None;
    }
    let patch = value_noise(
        mat_seed ^ u64::from(hit.prim),
        u / m.patch_scale_px,
        v / m.patch_scale_px,
    );
    match hit.material {
        Material::Matte => {}
        Material::Dark => {
            if patch < m.dark_dropout {
                return None;
            }
        }
        Material::Specular => {
            let p = if theta.to_degrees() < 25.0 {
                m.specular_dropout_normal
            } else {
                m.specular_dropout_oblique
            };
            if patch < p {
                return None;
            }
        }
        Material::Transparent => {
            if patch < m.transparent_dropout {
                return None;
            }
            if patch < m.transparent_dropout + m.transparent_see_through {
                hit = r.cast_among(row.camera(), ju, jv, Some(hit.prim))?;
                theta = fast_acos(-ray.dot(&hit.normal));
            }
        }
    }
    let deg = theta.to_degrees();
    if deg > m.grazing_start_deg {
        let p = ((deg - m.grazing_start_deg) / (m.grazing_end_deg - m.grazing_start_deg)).min(1.0);
        if value_noise(
            mat_seed ^ 0x6A2E,
            u / m.patch_scale_px,
            v / m.patch_scale_px,
        ) < p
        {
            return None;
        }
    }
    if r.in_projector_shadow(row.shadow(), &hit.point, ju, jv, hit.prim) {
        return None;
    }
    Some(Ideal {
        z: hit.z as f32,
        theta: theta as f32,
    })
}

/// acos by Abramowitz & Stegun 4.4.45 (error below 7e-5 rad): the incidence angle is
/// needed per pixel and libm's acos was a tenth of the render time.
fn fast_acos(x: f64) -> f64 {
    let x = x.clamp(-1.0, 1.0);
    let a = x.abs();
    let r =
        (1.0 - a).sqrt() * (1.570_728_8 + a * (-0.212_114_4 + a * (0.074_261 - 0.018_729_3 * a)));
    if x >= 0.0 {
        r
    } else {
        std::f64::consts::PI - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_steps_grow_with_z_squared() {
        let m = XtionModel::CALIBRATED;
        let s1 = m.quantization_step(1.0);
        let s2 = m.quantization_step(2.0);
        assert!((s2 / s1 - 4.0).abs() < 1e-9);
        // Real Kinect-class frames show about 2.8 mm at 1 m (see calibration).
        assert!((0.0025..0.0032).contains(&s1), "{s1}");
        // Quantized depths land on the disparity grid.
        let z = m.quantize(1.2345);
        assert!((z - 1.2345).abs() <= 0.5 * m.quantization_step(1.2345) * 1.01);
        assert_eq!(m.quantize(z), z);
    }

    #[test]
    fn axial_noise_follows_nguyen() {
        let m = XtionModel::CALIBRATED;
        assert!((m.axial_sigma(0.4, 0.0) - m.axial_a_m).abs() < 1e-12);
        assert!((m.axial_sigma(2.4, 0.0) - (m.axial_a_m + m.axial_b_per_m * 4.0)).abs() < 1e-12);
        // Nguyen et al.'s published coefficients, for reference: 1.2 mm at 0.4 m.
        let nguyen = XtionModel {
            axial_a_m: 0.0012,
            axial_b_per_m: 0.0019,
            ..m
        };
        assert!((nguyen.axial_sigma(1.4, 0.0) - 0.0031).abs() < 1e-12);
        assert!(m.axial_sigma(1.0, 1.2) > m.axial_sigma(1.0, 0.1));
        assert!(m.lateral_sigma_px(1.2) > m.lateral_sigma_px(0.0));
    }

    #[test]
    fn blob_field_marks_about_the_requested_share() {
        for p in [0.03, 0.1, 0.3] {
            let mut n = 0;
            for y in 0..200 {
                for x in 0..200 {
                    if blob_field(11, f64::from(x), f64::from(y), 14.0) > blob_threshold(p) {
                        n += 1;
                    }
                }
            }
            let share = f64::from(n) / 40_000.0;
            assert!((share - p).abs() < 0.6 * p, "asked {p}, got {share}");
        }
    }

    #[test]
    fn noise_grid_equals_value_noise() {
        let g = NoiseGrid::new(77, 8.0, 640, 480);
        for (u, v) in [(0, 0), (7, 9), (333, 41), (639, 479), (128, 256)] {
            let direct = value_noise(77, u as f64 / 8.0, v as f64 / 8.0);
            assert!((g.at_px(u, v) - direct).abs() < 1e-12, "{u} {v}");
        }
    }

    #[test]
    fn fast_acos_is_close() {
        for i in 0..=200 {
            let x = -1.0 + f64::from(i) / 100.0;
            assert!((fast_acos(x) - x.acos()).abs() < 1e-4, "{x}");
        }
    }
}
