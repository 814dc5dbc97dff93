//! Target height from the depth image: the supporting plane of the area, fitted in
//! the world frame given the camera height and tilt (for areas whose height the
//! areas file leaves to "estimate").

use nalgebra::{Matrix3, Vector3};

use crate::depth::Metres;
use crate::error::PlaneError;
use crate::geometry::{CameraPose, Intrinsics, Vec3};

/// A fitted horizontal surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Height of the plane above the floor at the inliers' centroid, m.
    pub height_m: f64,
    /// Angle between the plane's normal and the vertical, rad.
    pub tilt_rad: f64,
    pub inliers: usize,
    /// RMS distance of the inliers from the plane, m.
    pub rms_m: f64,
}

/// Points below this are floor, not a place to put things.
const MIN_SURFACE_M: f64 = 0.1;
/// Camera heights above this are refused (m): the histogram spans 0 to 0.5 m above it.
const MAX_CAMERA_M: f64 = 3.0;
/// Height histogram bin.
const BIN_M: f64 = 0.01;
/// Inlier band around the histogram peak.
const BAND_M: f64 = 0.02;
/// A fitted surface more tilted than this is not a supporting plane.
const MAX_TILT_RAD: f64 = 0.17;
/// Fewer sampled points than this on the surface and the fit is refused.
const MIN_INLIERS: usize = 300;

/// Fits the most populated horizontal surface seen by the camera (every 4th pixel
/// each way). Horizontal surfaces pile their points into one height bin; walls and
/// object sides spread theirs over many, so the peak of a height histogram finds the
/// surface and a least-squares plane through its band measures it.
pub fn estimate_support(
    frame: &Metres,
    k: &Intrinsics,
    camera_height: f64,
    tilt: f64,
) -> Result<PlaneFit, PlaneError> {
    if frame.width != k.width || frame.height != k.height {
        return Err(PlaneError::FrameSize {
            width: frame.width,
            height: frame.height,
            model_width: k.width,
            model_height: k.height,
        });
    }
    // The height histogram is sized from the camera height: it is checked here, not
    // only by the callers, so no value can size an allocation.
    if !(camera_height.is_finite()
        && camera_height > MIN_SURFACE_M
        && camera_height <= MAX_CAMERA_M)
    {
        return Err(PlaneError::CameraHeight {
            value: camera_height,
            min: MIN_SURFACE_M,
            max: MAX_CAMERA_M,
        });
    }
    if !(tilt.is_finite() && tilt.abs() <= std::f64::consts::FRAC_PI_2) {
        return Err(PlaneError::Tilt(tilt));
    }
    // The head is aimed at the area, so the surface under the image centre is the
    // one meant; the whole frame is the fallback. On generated frames the centre
    // alone fixed shelves and drawers whose neighbouring level showed more surface.
    let (w, h) = (frame.width, frame.height);
    fit_window(
        frame,
        k,
        camera_height,
        tilt,
        (w / 4, 3 * w / 4, h / 4, 3 * h / 4),
    )
    .or_else(|_| fit_window(frame, k, camera_height, tilt, (0, w, 0, h)))
}

fn fit_window(
    frame: &Metres,
    k: &Intrinsics,
    camera_height: f64,
    tilt: f64,
    (u0, u1, v0, v1): (u32, u32, u32, u32),
) -> Result<PlaneFit, PlaneError> {
    let pose = CameraPose::from_pan_tilt(Vec3::new(0.0, 0.0, camera_height), 0.0, tilt);
    let mut pts: Vec<Vec3> = Vec::new();
    for v in (v0..v1).step_by(4) {
        for u in (u0..u1).step_by(4) {
            let z = frame.data[(v * frame.width + u) as usize];
            if !z.is_finite() {
                continue;
            }
            let p = pose.position + pose.pixel_ray(k, f64::from(u), f64::from(v)) * f64::from(z);
            if p.z > MIN_SURFACE_M && p.z < camera_height + 0.5 {
                pts.push(p);
            }
        }
    }
    if pts.len() < MIN_INLIERS {
        return Err(PlaneError::FewPoints(pts.len()));
    }
    let bins = ((camera_height + 0.5) / BIN_M).ceil() as usize + 2;
    let mut hist = vec![0usize; bins];
    for p in &pts {
        hist[(p.z / BIN_M) as usize] += 1;
    }
    // Three-bin window: a surface's noise spreads it over neighbouring bins.
    let (peak, _) = (1..bins - 1)
        .map(|i| (i, hist[i - 1] + hist[i] + hist[i + 1]))
        .max_by_key(|&(i, n)| (n, std::cmp::Reverse(i)))
        .ok_or(PlaneError::Degenerate("no height bins"))?;
    let centre = (peak as f64 + 0.5) * BIN_M;
    let band: Vec<&Vec3> = pts
        .iter()
        .filter(|p| (p.z - centre).abs() <= BAND_M)
        .collect();
    if band.len() < MIN_INLIERS {
        return Err(PlaneError::NoSurface {
            height_m: centre,
            points: band.len(),
            min: MIN_INLIERS,
        });
    }
    // Plane through the centroid; the normal is the eigenvector of the smallest
    // eigenvalue of the scatter matrix.
    let n = band.len() as f64;
    let c: Vector3<f64> = band.iter().fold(Vector3::zeros(), |a, p| a + **p) / n;
    let scatter: Matrix3<f64> = band.iter().fold(Matrix3::zeros(), |a, p| {
        let d = **p - c;
        a + d * d.transpose()
    });
    let eig = scatter.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .ok_or(PlaneError::Degenerate("no eigenvalues"))?;
    let normal = eig.eigenvectors.column(imin).into_owned();
    let tilt_rad = normal.z.abs().min(1.0).acos();
    let rms_m = (eig.eigenvalues[imin].max(0.0) / n).sqrt();
    if tilt_rad > MAX_TILT_RAD {
        return Err(PlaneError::Tilted {
            height_m: c.z,
            tilt_deg: tilt_rad.to_degrees(),
        });
    }
    Ok(PlaneFit {
        height_m: c.z,
        tilt_rad,
        inliers: band.len(),
        rms_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic table top 0.7 m high, 1 m ahead, under a camera 1.1 m up looking
    /// down 0.5 rad: the fit must find 0.7 m.
    #[test]
    fn finds_a_flat_surface() {
        let k = Intrinsics::XTION;
        let (h, tilt, table) = (1.1, -0.5, 0.7);
        let pose = CameraPose::from_pan_tilt(Vec3::new(0.0, 0.0, h), 0.0, tilt);
        let mut data = vec![f32::NAN; k.pixels()];
        for v in 0..k.height {
            for u in 0..k.width {
                let r = pose.pixel_ray(&k, f64::from(u), f64::from(v));
                // Intersect the ray with z = table, then the floor beyond the table.
                let t = (table - h) / r.z;
                let p = pose.position + r * t;
                let z = if t > 0.0 && p.x > 0.5 && p.x < 1.3 {
                    t
                } else {
                    let t = -h / r.z;
                    if t > 0.0 { t } else { continue }
                };
                data[(v * k.width + u) as usize] = z as f32;
            }
        }
        let frame = Metres {
            width: k.width,
            height: k.height,
            data,
        };
        let fit = estimate_support(&frame, &k, h, tilt).unwrap();
        assert!((fit.height_m - table).abs() < 0.005, "{fit:?}");
        assert!(fit.tilt_rad < 0.01, "{fit:?}");
        // Looking at the same frame with the wrong camera height moves the surface.
        let off = estimate_support(&frame, &k, h + 0.1, tilt).unwrap();
        assert!((off.height_m - (table + 0.1)).abs() < 0.01, "{off:?}");
    }

    #[test]
    fn refuses_frames_without_a_surface() {
        let k = Intrinsics::XTION;
        let frame = Metres {
            width: k.width,
            height: k.height,
            data: vec![f32::NAN; k.pixels()],
        };
        assert!(
            estimate_support(&frame, &k, 1.0, -0.5)
                .unwrap_err()
                .to_string()
                .contains("valid points")
        );
        let small = Metres {
            width: 4,
            height: 4,
            data: vec![1.0; 16],
        };
        assert!(
            estimate_support(&small, &k, 1.0, -0.5)
                .unwrap_err()
                .to_string()
                .contains("4x4")
        );
        // A camera height no robot has (the kinematics of an absurd arm lift) is an
        // error, not a histogram of 4e17 bins.
        let flat = Metres {
            width: k.width,
            height: k.height,
            data: vec![1.0; k.pixels()],
        };
        for (h, tilt) in [
            (1e16, -0.5),
            (f64::NAN, -0.5),
            (-1.0, -0.5),
            (1.0, f64::INFINITY),
            (1.0, 7.0),
        ] {
            let e = estimate_support(&flat, &k, h, tilt).unwrap_err();
            assert!(e.to_string().contains("outside"), "{h} {tilt}: {e}");
        }
    }
}
