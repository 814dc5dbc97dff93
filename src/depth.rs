//! Depth images as the Xtion publishes them (16UC1, millimetres, 0 = no data) and their
//! PNG storage. Preprocessing for the networks will live here too, so that training and
//! the node share one function.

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
