//! PNG plots of the evaluation report: learning curves and the confusion matrix,
//! drawn with the image crate and the 8x8 bitmap font (no plotting stack needed).

use std::path::Path;

use image::{Rgb, RgbImage};

use crate::draw::draw_text;
use crate::error::ModelError;

const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const GREY: Rgb<u8> = Rgb([200, 200, 200]);

/// Distinct line colours, in legend order.
pub const PALETTE: [Rgb<u8>; 6] = [
    Rgb([31, 119, 180]),
    Rgb([214, 39, 40]),
    Rgb([44, 160, 44]),
    Rgb([255, 127, 14]),
    Rgb([148, 103, 189]),
    Rgb([140, 86, 75]),
];

fn save(img: &RgbImage, path: &Path) -> Result<(), ModelError> {
    img.save(path).map_err(|e| ModelError::Io {
        path: path.to_path_buf(),
        error: std::io::Error::other(e.to_string()),
    })
}

fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb<u8>) {
    let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        for (dx, dy) in [(0, 0), (0, 1)] {
            let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, c);
            }
        }
    }
}

/// One curve per series against the epoch, with the value range and a legend.
pub fn line_chart(path: &Path, title: &str, series: &[(&str, &[f64])]) -> Result<(), ModelError> {
    let (w, h) = (900u32, 420u32);
    let (left, right, top, bottom) = (70.0, 20.0, 40.0, 50.0);
    let mut img = RgbImage::from_pixel(w, h, WHITE);
    draw_text(&mut img, 10, 10, title, BLACK);
    let values = series
        .iter()
        .flat_map(|(_, v)| v.iter())
        .filter(|v| v.is_finite());
    let (mut lo, mut hi) = values.fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    if lo > hi {
        lo = 0.0;
        hi = 1.0;
    }
    if (hi - lo).abs() < 1e-12 {
        hi = lo + 1.0;
    }
    let n = series
        .iter()
        .map(|(_, v)| v.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let pw = f64::from(w) - left - right;
    let ph = f64::from(h) - top - bottom;
    let px = |i: usize| left + pw * i as f64 / (n - 1) as f64;
    let py = |v: f64| top + ph * (1.0 - (v - lo) / (hi - lo));
    for k in 0..=4 {
        let v = lo + (hi - lo) * k as f64 / 4.0;
        let y = py(v);
        line(&mut img, (left, y), (left + pw, y), GREY);
        draw_text(&mut img, 4, y as u32 - 4, &format!("{v:7.3}"), BLACK);
    }
    line(&mut img, (left, top), (left, top + ph), BLACK);
    line(&mut img, (left, top + ph), (left + pw, top + ph), BLACK);
    draw_text(&mut img, left as u32, (top + ph) as u32 + 8, "0", BLACK);
    let last = format!("{} epochs", n - 1);
    draw_text(
        &mut img,
        (left + pw) as u32 - 8 * last.len() as u32,
        (top + ph) as u32 + 8,
        &last,
        BLACK,
    );
    for (k, (name, v)) in series.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        for i in 1..v.len() {
            if v[i - 1].is_finite() && v[i].is_finite() {
                line(&mut img, (px(i - 1), py(v[i - 1])), (px(i), py(v[i])), c);
            }
        }
        let lx = left as u32 + 10 + 150 * k as u32;
        let ly = h - 18;
        for dx in 0..16 {
            img.put_pixel(lx + dx, ly + 3, c);
            img.put_pixel(lx + dx, ly + 4, c);
        }
        draw_text(&mut img, lx + 20, ly, name, BLACK);
    }
    save(&img, path)
}

/// A row-normalised confusion matrix (percent per true class) as a grey-scale grid.
pub fn confusion(path: &Path, title: &str, percent: &[[f64; 4]; 4]) -> Result<(), ModelError> {
    let cell = 80u32;
    let (ox, oy) = (70u32, 60u32);
    let mut img = RgbImage::from_pixel(ox + 4 * cell + 20, oy + 4 * cell + 40, WHITE);
    draw_text(&mut img, 10, 10, title, BLACK);
    draw_text(&mut img, ox + 2 * cell - 40, 35, "predicted", BLACK);
    draw_text(&mut img, 4, oy + 2 * cell, "true", BLACK);
    for i in 0..4u32 {
        draw_text(
            &mut img,
            ox + i * cell + cell / 2 - 8,
            oy - 12,
            &format!("A{}", i + 1),
            BLACK,
        );
        draw_text(
            &mut img,
            ox - 24,
            oy + i * cell + cell / 2 - 4,
            &format!("A{}", i + 1),
            BLACK,
        );
        for j in 0..4u32 {
            let p = percent[i as usize][j as usize].clamp(0.0, 100.0);
            let g = (255.0 - 2.2 * p).clamp(0.0, 255.0) as u8;
            for y in 0..cell - 2 {
                for x in 0..cell - 2 {
                    img.put_pixel(ox + j * cell + x, oy + i * cell + y, Rgb([g, g, g]));
                }
            }
            let fg = if g < 128 { WHITE } else { BLACK };
            let t = format!("{p:.0}");
            draw_text(
                &mut img,
                ox + j * cell + cell / 2 - 4 * t.len() as u32,
                oy + i * cell + cell / 2 - 4,
                &t,
                fg,
            );
        }
    }
    save(&img, path)
}
