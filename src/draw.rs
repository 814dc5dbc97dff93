//! Text on the PNG reports (data set contact sheets, learning curves, reliability
//! diagrams): an 8x8 bitmap font, so that the figures need no font files.

use image::{Rgb, RgbImage};

/// Writes ASCII text with the 8x8 bitmap font, clipped to the image.
pub fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, fg: Rgb<u8>) {
    for (n, ch) in text.chars().enumerate() {
        let code = ch as usize;
        let glyph = if code < 128 {
            font8x8::legacy::BASIC_LEGACY[code]
        } else {
            font8x8::legacy::BASIC_LEGACY[b'?' as usize]
        };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 1 {
                    let (px, py) = (x + n as u32 * 8 + col, y + row as u32);
                    if px < img.width() && py < img.height() {
                        img.put_pixel(px, py, fg);
                    }
                }
            }
        }
    }
}
