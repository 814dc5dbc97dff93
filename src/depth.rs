//! Depth images as the Xtion publishes them (16UC1, millimetres, 0 = no data) and their
//! PNG storage; decoding of the ROS encodings the node receives (16UC1 in mm on the
//! robot, 32FC1 in m in simulation); and the one preprocessing function that training
//! and the node share.

use std::io::{BufWriter, Write};
use std::path::Path;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ColorType, ExtendedColorType, ImageDecoder, ImageEncoder, ImageReader};

use crate::error::DepthError;

/// A depth frame in millimetres, row-major, 0 meaning "no data".
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u16>,
}

impl DepthImage {
    pub fn new(width: u32, height: u32, data: Vec<u16>) -> Result<Self, DepthError> {
        let expected = width as usize * height as usize;
        if data.len() != expected {
            return Err(DepthError::BufferSize {
                width,
                height,
                expected,
                got: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    pub fn get(&self, x: u32, y: u32) -> u16 {
        self.data[(y * self.width + x) as usize]
    }

    /// Share of pixels with no data.
    pub fn invalid_fraction(&self) -> f64 {
        if self.data.is_empty() {
            return 1.0;
        }
        self.data.iter().filter(|d| **d == 0).count() as f64 / self.data.len() as f64
    }

    /// Opens an image file and its decoder, with errors naming the path.
    fn decoder(path: &Path) -> Result<impl ImageDecoder, DepthError> {
        let read_err = |error| DepthError::Read {
            path: path.to_path_buf(),
            error,
        };
        ImageReader::open(path)
            .map_err(|e| read_err(image::ImageError::IoError(e)))?
            .with_guessed_format()
            .map_err(|e| read_err(image::ImageError::IoError(e)))?
            .into_decoder()
            .map_err(read_err)
    }

    /// Reads a single-channel 16-bit PNG (or any 16-bit grey format `image` decodes).
    pub fn read_png(path: &Path) -> Result<Self, DepthError> {
        let decoder = Self::decoder(path)?;
        if decoder.color_type() != ColorType::L16 {
            return Err(DepthError::WrongPixelFormat {
                path: path.to_path_buf(),
                found: format!("{:?}", decoder.color_type()),
            });
        }
        let (w, h) = decoder.dimensions();
        let img = image::DynamicImage::from_decoder(decoder).map_err(|error| DepthError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::new(w, h, img.into_luma16().into_raw())
    }

    /// Reads only the PNG header: (width, height, colour type), for cheap validation.
    pub fn probe_png(path: &Path) -> Result<(u32, u32, ColorType), DepthError> {
        let decoder = Self::decoder(path)?;
        let (w, h) = decoder.dimensions();
        Ok((w, h, decoder.color_type()))
    }

    /// Reads a depth PNG and checks it is 16-bit grey of the given size.
    pub fn read_png_checked(path: &Path, width: u32, height: u32) -> Result<Self, DepthError> {
        let img = Self::read_png(path)?;
        if img.width != width || img.height != height {
            return Err(DepthError::WrongSize {
                path: path.to_path_buf(),
                expected_w: width,
                expected_h: height,
                w: img.width,
                h: img.height,
            });
        }
        Ok(img)
    }

    /// Encodes as a 16-bit grey PNG. The encoder settings are fixed so that the same
    /// frame always gives the same bytes.
    pub fn encode_png(&self, out: impl Write) -> Result<(), image::ImageError> {
        // PNG stores 16-bit samples big-endian; `image` expects native-endian bytes for
        // L16 input and converts itself.
        let bytes: Vec<u8> = self.data.iter().flat_map(|v| v.to_ne_bytes()).collect();
        PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Up).write_image(
            &bytes,
            self.width,
            self.height,
            ExtendedColorType::L16,
        )
    }

    pub fn write_png(&self, path: &Path) -> Result<(), DepthError> {
        let write_err = |error| DepthError::Write {
            path: path.to_path_buf(),
            error,
        };
        let file =
            std::fs::File::create(path).map_err(|e| write_err(image::ImageError::IoError(e)))?;
        let mut w = BufWriter::new(file);
        self.encode_png(&mut w).map_err(write_err)?;
        w.flush()
            .map_err(|e| write_err(image::ImageError::IoError(e)))
    }
}

/// The largest side accepted from a message: far beyond any depth camera, small enough
/// that a corrupt header cannot make us allocate gigabytes.
pub const MAX_SIDE: u32 = 8192;

/// Depth encodings of sensor_msgs/Image, each with its rule for "no data"
/// (depth_image_proc's depth traits: 0 for integers, non-finite for floats).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// 16UC1 (or mono16): millimetres, 0 = no data.
    Millimetres16,
    /// 32FC1: metres, NaN or infinite = no data (Gazebo uses -inf/+inf out of range).
    Metres32,
}

impl Encoding {
    pub fn parse(encoding: &str) -> Result<Self, DepthError> {
        match encoding {
            "16UC1" | "mono16" => Ok(Self::Millimetres16),
            "32FC1" => Ok(Self::Metres32),
            other => Err(DepthError::UnsupportedEncoding {
                encoding: other.to_string(),
            }),
        }
    }

    pub fn bytes_per_pixel(self) -> u32 {
        match self {
            Self::Millimetres16 => 2,
            Self::Metres32 => 4,
        }
    }
}

/// A depth frame in metres, row-major; NaN = no data.
#[derive(Debug, Clone, PartialEq)]
pub struct Metres {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl Metres {
    /// Decodes the fields of a sensor_msgs/Image, checking every size first.
    pub fn from_image_msg(
        encoding: &str,
        width: u32,
        height: u32,
        step: u32,
        big_endian: bool,
        data: &[u8],
    ) -> Result<Self, DepthError> {
        let enc = Encoding::parse(encoding)?;
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(DepthError::AbsurdSize {
                width,
                height,
                max: MAX_SIDE,
            });
        }
        let bpp = enc.bytes_per_pixel();
        if u64::from(step) < u64::from(width) * u64::from(bpp) {
            return Err(DepthError::BadStep {
                step,
                width,
                bytes_per_pixel: bpp,
            });
        }
        let expected = step as usize * height as usize;
        if data.len() != expected {
            return Err(DepthError::DataSize {
                got: data.len(),
                expected,
                height,
                step,
            });
        }
        let mut out = Vec::with_capacity(width as usize * height as usize);
        for row in data.chunks_exact(step as usize) {
            let px = &row[..(width * bpp) as usize];
            match enc {
                Encoding::Millimetres16 => out.extend(px.chunks_exact(2).map(|b| {
                    let mm = if big_endian {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    };
                    if mm == 0 {
                        f32::NAN
                    } else {
                        f32::from(mm) / 1000.0
                    }
                })),
                Encoding::Metres32 => out.extend(px.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let m = if big_endian {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if m.is_finite() && m > 0.0 {
                        m
                    } else {
                        f32::NAN
                    }
                })),
            }
        }
        let m = Self {
            width,
            height,
            data: out,
        };
        if m.data.iter().all(|v| v.is_nan()) {
            return Err(DepthError::NoValidPixels { width, height });
        }
        Ok(m)
    }
}

impl DepthImage {
    /// The frame in metres (NaN = no data).
    pub fn to_metres(&self) -> Metres {
        Metres {
            width: self.width,
            height: self.height,
            data: self
                .data
                .iter()
                .map(|&mm| {
                    if mm == 0 {
                        f32::NAN
                    } else {
                        f32::from(mm) / 1000.0
                    }
                })
                .collect(),
        }
    }
}

/// How a depth frame becomes network input.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Preprocess {
    /// Side of the square blocks averaged into one input pixel (4: 640x480 -> 160x120).
    pub pool: u32,
    /// Depths are mapped linearly from [z_near, z_far] m to [0, 1] and clamped.
    pub z_near: f32,
    pub z_far: f32,
}

impl Preprocess {
    /// The Xtion's working range, pooled 4x.
    pub const XTION: Preprocess = Preprocess {
        pool: 4,
        z_near: 0.45,
        z_far: 4.0,
    };

    /// Output size (width, height) for an input size; partial blocks at the right and
    /// bottom edges are dropped.
    pub fn output_size(&self, width: u32, height: u32) -> (u32, u32) {
        (width / self.pool.max(1), height / self.pool.max(1))
    }

    /// Two planes of `output_size` pixels, row-major, one after the other: the mean
    /// normalised depth of the valid pixels of each block (0 where none is valid), and
    /// the share of valid pixels in the block. Holes are thus told apart from near
    /// surfaces instead of being read as depth 0. The one function that training and
    /// the node use.
    pub fn apply(&self, m: &Metres) -> Vec<f32> {
        let p = self.pool.max(1) as usize;
        let (ow, oh) = self.output_size(m.width, m.height);
        let (ow, oh, w) = (ow as usize, oh as usize, m.width as usize);
        let span = (self.z_far - self.z_near).max(1e-6);
        let mut out = vec![0.0f32; 2 * ow * oh];
        let (depth, valid) = out.split_at_mut(ow * oh);
        // Row by row into one accumulator per block, without branches, so the inner
        // loop vectorises (a capture decodes and preprocesses every frame it takes).
        // The additions keep the order of a block-by-block loop (rows, then pixels),
        // so the planes are bit-identical to what the shipped models were trained on.
        let (mut sum, mut cnt) = (vec![0.0f32; ow], vec![0u32; ow]);
        let (mut rv, mut rc) = (vec![0.0f32; ow * p], vec![0u32; ow * p]);
        for by in 0..oh {
            sum.fill(0.0);
            cnt.fill(0);
            for y in by * p..(by + 1) * p {
                // Element-wise first (vectorises), then the per-block additions.
                let row = &m.data[y * w..y * w + ow * p];
                for ((z, v), c) in row.iter().zip(rv.iter_mut()).zip(rc.iter_mut()) {
                    let ok = !z.is_nan();
                    let n = ((z - self.z_near) / span).clamp(0.0, 1.0);
                    *v = if ok { n } else { 0.0 };
                    *c = u32::from(ok);
                }
                for (bx, (s, c)) in sum.iter_mut().zip(cnt.iter_mut()).enumerate() {
                    for k in bx * p..(bx + 1) * p {
                        *s += rv[k];
                        *c += rc[k];
                    }
                }
            }
            for bx in 0..ow {
                let i = by * ow + bx;
                if cnt[bx] > 0 {
                    depth[i] = sum[bx] / cnt[bx] as f32;
                }
                valid[i] = cnt[bx] as f32 / (p * p) as f32;
            }
        }
        out
    }
}

/// Marks every pixel of a `w` x `h` mask within `radius` (Chebyshev) of a marked one:
/// the sensor model's edge bands and the measurement's flat holes both grow masks so.
pub fn dilate(mask: &[bool], w: usize, h: usize, radius: usize) -> Vec<bool> {
    // Separable, rows then columns; each line is one pass each way that carries the
    // distance to the last mark, so the cost does not grow with the radius.
    let mut rows = vec![false; w * h];
    for v in 0..h {
        spread(
            &mask[v * w..(v + 1) * w],
            &mut rows[v * w..(v + 1) * w],
            radius,
        );
    }
    let mut out = vec![false; w * h];
    if w > 0 {
        for u in 0..w {
            let column: Vec<bool> = rows[u..].iter().step_by(w).copied().collect();
            let mut marked = vec![false; h];
            spread(&column, &mut marked, radius);
            for (v, m) in marked.into_iter().enumerate() {
                out[v * w + u] = m;
            }
        }
    }
    out
}

/// Sets `out[i]` where some `line[j]` within `radius` of `i` is set (`out` as long as
/// `line`).
fn spread(line: &[bool], out: &mut [bool], radius: usize) {
    let mut last: Option<usize> = None;
    for (i, &m) in line.iter().enumerate() {
        if m {
            last = Some(i);
        }
        if last.is_some_and(|l| i - l <= radius) {
            out[i] = true;
        }
    }
    let mut next: Option<usize> = None;
    for (i, &m) in line.iter().enumerate().rev() {
        if m {
            next = Some(i);
        }
        if next.is_some_and(|n| n - i <= radius) {
            out[i] = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_both_encodings_with_their_invalid_values() {
        let mm: Vec<u8> = [0u16, 1000, 2500, 0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let m = Metres::from_image_msg("16UC1", 2, 2, 4, false, &mm).expect("decode");
        assert!(m.data[0].is_nan() && m.data[3].is_nan());
        assert_eq!((m.data[1], m.data[2]), (1.0, 2.5));
        let be: Vec<u8> = [0u16, 1000].iter().flat_map(|v| v.to_be_bytes()).collect();
        let m = Metres::from_image_msg("mono16", 2, 1, 4, true, &be).expect("decode");
        assert_eq!(m.data[1], 1.0);
        let f: Vec<u8> = [f32::NEG_INFINITY, 1.5, f32::NAN, f32::INFINITY, -1.0, 0.7]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        // Rows padded to 16 bytes: 3 pixels of 4 bytes plus 4 bytes of padding.
        let mut padded = f[..12].to_vec();
        padded.extend([0; 4]);
        padded.extend(&f[12..]);
        padded.extend([0; 4]);
        let m = Metres::from_image_msg("32FC1", 3, 2, 16, false, &padded).expect("decode");
        let valid: Vec<f32> = m.data.iter().copied().filter(|v| !v.is_nan()).collect();
        assert_eq!(valid, vec![1.5, 0.7]);
    }

    #[test]
    fn bad_messages_are_rejected_specifically() {
        let ok = vec![0u8, 4];
        assert!(matches!(
            Metres::from_image_msg("rgb8", 1, 1, 2, false, &ok),
            Err(DepthError::UnsupportedEncoding { .. })
        ));
        assert!(matches!(
            Metres::from_image_msg("16UC1", 0, 1, 2, false, &ok),
            Err(DepthError::AbsurdSize { .. })
        ));
        assert!(matches!(
            Metres::from_image_msg("16UC1", 100_000, 1, 200_000, false, &ok),
            Err(DepthError::AbsurdSize { .. })
        ));
        assert!(matches!(
            Metres::from_image_msg("16UC1", 2, 1, 2, false, &ok),
            Err(DepthError::BadStep { .. })
        ));
        assert!(matches!(
            Metres::from_image_msg("16UC1", 1, 2, 2, false, &ok),
            Err(DepthError::DataSize { .. })
        ));
        assert!(matches!(
            Metres::from_image_msg("16UC1", 1, 1, 2, false, &[0, 0]),
            Err(DepthError::NoValidPixels { .. })
        ));
        let nan = f32::NAN.to_le_bytes();
        assert!(matches!(
            Metres::from_image_msg("32FC1", 1, 1, 4, false, &nan),
            Err(DepthError::NoValidPixels { .. })
        ));
    }

    /// The block-by-block loop the shipped models were trained with; the fast path
    /// must give the same bits.
    fn preprocess_reference(pp: &Preprocess, m: &Metres) -> Vec<f32> {
        let p = pp.pool as usize;
        let (ow, oh) = pp.output_size(m.width, m.height);
        let (ow, oh, w) = (ow as usize, oh as usize, m.width as usize);
        let span = (pp.z_far - pp.z_near).max(1e-6);
        let mut out = vec![0.0f32; 2 * ow * oh];
        for by in 0..oh {
            for bx in 0..ow {
                let (mut sum, mut n) = (0.0f32, 0u32);
                for y in by * p..(by + 1) * p {
                    for &z in &m.data[y * w + bx * p..y * w + (bx + 1) * p] {
                        if !z.is_nan() {
                            sum += ((z - pp.z_near) / span).clamp(0.0, 1.0);
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    out[by * ow + bx] = sum / n as f32;
                }
                out[ow * oh + by * ow + bx] = n as f32 / (p * p) as f32;
            }
        }
        out
    }

    #[test]
    fn fast_preprocessing_is_bit_identical() {
        let mut rng = crate::rng::Rng::new(7);
        let (w, h) = (642u32, 483u32);
        let data = (0..w * h)
            .map(|_| {
                if rng.uniform() < 0.2 {
                    f32::NAN
                } else {
                    (0.2 + 5.0 * rng.uniform()) as f32
                }
            })
            .collect();
        let m = Metres {
            width: w,
            height: h,
            data,
        };
        let got = Preprocess::XTION.apply(&m);
        let want = preprocess_reference(&Preprocess::XTION, &m);
        assert_eq!(got.len(), want.len());
        assert!(
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }

    #[test]
    fn preprocessing_pools_valid_pixels_and_keeps_a_validity_plane() {
        let p = Preprocess {
            pool: 2,
            z_near: 0.5,
            z_far: 2.5,
        };
        // 4x2 frame: left block all 1.5 m; right block has two holes and 0.5 / 2.5 m.
        let nan = f32::NAN;
        let m = Metres {
            width: 4,
            height: 2,
            data: vec![1.5, 1.5, nan, 0.5, 1.5, 1.5, 2.5, nan],
        };
        let out = p.apply(&m);
        assert_eq!(p.output_size(4, 2), (2, 1));
        assert_eq!(out, vec![0.5, 0.5, 1.0, 0.5]);
        let img =
            DepthImage::new(4, 2, vec![1500, 1500, 0, 500, 1500, 1500, 2500, 0]).expect("img");
        assert_eq!(
            p.apply(&img.to_metres()),
            out,
            "PNG frames and messages agree"
        );
    }

    #[test]
    fn png_round_trip_is_lossless() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("d.png");
        let data: Vec<u16> = (0..64 * 48).map(|i| (i * 37 % 65535) as u16).collect();
        let img = DepthImage::new(64, 48, data).expect("size");
        img.write_png(&path).expect("write");
        let back = DepthImage::read_png_checked(&path, 64, 48).expect("read");
        assert_eq!(img, back);
    }

    #[test]
    fn wrong_size_and_format_are_reported() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("d.png");
        DepthImage::new(4, 3, vec![1; 12])
            .expect("size")
            .write_png(&path)
            .expect("write");
        let err = DepthImage::read_png_checked(&path, 640, 480).unwrap_err();
        assert!(
            matches!(err, DepthError::WrongSize { w: 4, h: 3, .. }),
            "{err}"
        );

        let rgb = dir.path().join("rgb.png");
        image::RgbImage::new(2, 2).save(&rgb).expect("save rgb");
        let err = DepthImage::read_png(&rgb).unwrap_err();
        assert!(matches!(err, DepthError::WrongPixelFormat { .. }), "{err}");

        let junk = dir.path().join("junk.png");
        std::fs::write(&junk, b"not a png").expect("write junk");
        assert!(matches!(
            DepthImage::read_png(&junk).unwrap_err(),
            DepthError::Read { .. }
        ));
        assert!(DepthImage::new(2, 2, vec![0; 3]).is_err());
    }

    #[test]
    fn dilation_reaches_radius() {
        let mut m = vec![false; 25];
        m[12] = true;
        let d = dilate(&m, 5, 5, 1);
        assert_eq!(d.iter().filter(|x| **x).count(), 9);
    }

    #[test]
    fn dilation_equals_the_chebyshev_definition() {
        let mut rng = crate::rng::Rng::new(7);
        for (w, h, radius, p) in [
            (13, 7, 0, 0.2),
            (13, 7, 2, 0.05),
            (1, 9, 3, 0.2),
            (31, 17, 10, 0.01),
        ] {
            let m: Vec<bool> = (0..w * h).map(|_| rng.chance(p)).collect();
            let d = dilate(&m, w, h, radius);
            for v in 0..h {
                for u in 0..w {
                    let want = (0..h).any(|y| {
                        (0..w).any(|x| {
                            m[y * w + x] && x.abs_diff(u) <= radius && y.abs_diff(v) <= radius
                        })
                    });
                    assert_eq!(d[v * w + u], want, "{w}x{h} r{radius} at ({u}, {v})");
                }
            }
        }
        assert!(dilate(&[], 0, 0, 3).is_empty());
    }
}
