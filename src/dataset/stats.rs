//! `mmcgan dataset stats`: the paper's two data set tables for a data set on disk and
//! a contact sheet of depth previews a person can look at.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

use image::{Rgb, RgbImage};

use crate::draw::draw_text;

use super::format::{Dataset, SampleRecord, count_by_split};
use crate::depth::DepthImage;
use crate::domain::class::Class;
use crate::domain::furniture::FurnitureKind;
use crate::domain::rule::Reason;
use crate::error::DatasetError;

/// `tab:data_coll`: instances, target areas and images per furniture kind.
pub fn collection_table(samples: &[SampleRecord]) -> String {
    let mut rows: BTreeMap<FurnitureKind, (BTreeSet<&str>, BTreeSet<&str>, usize)> =
        BTreeMap::new();
    for r in samples {
        let e = rows.entry(r.furniture).or_default();
        e.0.insert(&r.instance);
        e.1.insert(&r.area_id);
        e.2 += 1;
    }
    let mut s = String::new();
    let _ = writeln!(s, "Data collection statistics (tab:data_coll)");
    let _ = writeln!(
        s,
        "{:<8} {:>9} {:>13} {:>7}",
        "#", "Instance", "Target areas", "Images"
    );
    let (mut ti, mut ta, mut tn) = (0, 0, 0);
    for kind in FurnitureKind::ALL {
        let (i, a, n) = rows
            .get(&kind)
            .map(|e| (e.0.len(), e.1.len(), e.2))
            .unwrap_or((0, 0, 0));
        let name = kind.name();
        let cap = name[..1].to_uppercase() + &name[1..];
        let _ = writeln!(s, "{cap:<8} {i:>9} {a:>13} {n:>7}");
        ti += i;
        ta += a;
        tn += n;
    }
    let _ = writeln!(s, "{:<8} {ti:>9} {ta:>13} {tn:>7}", "Sum");
    s
}

/// `tab:data_table`: samples per class and split.
pub fn split_table(samples: &[SampleRecord], unseen: bool) -> String {
    let counts = count_by_split(samples, unseen);
    let total = samples.len().max(1);
    let mut s = String::new();
    let title = if unseen {
        "Statistics of the data set, unseen-areas split"
    } else {
        "Statistics of the data set (tab:data_table)"
    };
    let _ = writeln!(s, "{title}");
    let _ = writeln!(
        s,
        "{:<4} {:>12} {:>12} {:>12} {:>6}",
        "#", "Train", "Valid", "Test", "Sum"
    );
    for c in Class::ALL {
        let v: Vec<usize> = counts.values().map(|k| k[c.index()]).collect();
        let sum: usize = v.iter().sum();
        let _ = writeln!(
            s,
            "{:<4} {:>12} {:>12} {:>12} {:>6}",
            c.name(),
            v[0],
            v[1],
            v[2],
            sum
        );
    }
    let t: Vec<usize> = counts.values().map(|k| k.iter().sum()).collect();
    let pct = |x: usize| format!("{x} ({:.1} %)", 100.0 * x as f64 / total as f64);
    let _ = writeln!(
        s,
        "{:<4} {:>12} {:>12} {:>12} {:>6}",
        "Sum",
        pct(t[0]),
        pct(t[1]),
        pct(t[2]),
        samples.len()
    );
    s
}

/// Extra facts a reader of the data set wants: noise, instruction types, reasons.
pub fn facts_table(samples: &[SampleRecord]) -> String {
    let n = samples.len().max(1) as f64;
    let mut s = String::new();
    let noisy = samples.iter().filter(|r| r.label != r.label_clean).count();
    let named = samples
        .iter()
        .filter(|r| r.facts.instruction_type == crate::domain::language::InstructionType::Named)
        .count();
    let _ = writeln!(
        s,
        "Label noise: {noisy} of {} labels differ from the rule's ({:.1} %)",
        samples.len(),
        100.0 * noisy as f64 / n
    );
    let _ = writeln!(
        s,
        "Instructions naming furniture (I_Y): {named}, naming none (I_N): {}",
        samples.len() - named
    );
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for r in samples {
        for reason in &r.facts.reasons {
            *reasons.entry(format!("{reason:?}")).or_default() += 1;
        }
    }
    let list: Vec<String> = reasons.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(
        s,
        "Factors setting the rule's class (A2-A4): {}",
        list.join(", ")
    );
    let decided = language_decided(samples);
    let _ = writeln!(
        s,
        "Decided by the language (the rule's class would change if neither sentence named a furniture): {} of {} ({:.1} %)",
        decided,
        samples.len(),
        100.0 * decided as f64 / n
    );
    let mut same = [[0usize; 2]; 4];
    for r in samples {
        if let Some(k) = r.facts.instruction_furniture {
            let row = FurnitureKind::ALL
                .iter()
                .position(|x| *x == r.furniture)
                .unwrap_or(0);
            same[row][usize::from(k == r.furniture)] += 1;
        }
    }
    let cells: Vec<String> = FurnitureKind::ALL
        .iter()
        .zip(same)
        .map(|(k, [other, own])| {
            let total = (own + other).max(1);
            format!("{} {:.0} %", k.name(), 100.0 * own as f64 / total as f64)
        })
        .collect();
    let _ = writeln!(
        s,
        "I_Y naming the kind in view, per kind in view (1 in 4 when drawn independently): {}",
        cells.join(", ")
    );
    s
}

/// Samples whose noise-free class the sentences' furniture decides: every factor
/// that set the class is a language factor (another kind named, a table/desk
/// mix-up, the context naming this kind as the source), so without them the rule
/// would give a better class.
pub fn language_decided(samples: &[SampleRecord]) -> usize {
    samples
        .iter()
        .filter(|r| {
            !r.facts.reasons.is_empty()
                && r.facts.reasons.iter().all(|x| {
                    matches!(
                        x,
                        Reason::FurnitureMismatch | Reason::TableDeskMismatch | Reason::Source
                    )
                })
        })
        .count()
}

/// Opens a data set, checks every record and image, and returns the report text.
pub fn report(ds: &Dataset) -> String {
    let mut s = String::new();
    let m = &ds.manifest;
    let _ = writeln!(
        s,
        "Data set {} (preset {}, pairing {}, seed {}, generator {} {})",
        ds.dir.display(),
        m.preset,
        m.pairing,
        m.seed,
        m.generator,
        m.generator_version
    );
    let _ = writeln!(s);
    s.push_str(&collection_table(&ds.samples));
    let _ = writeln!(s);
    s.push_str(&split_table(&ds.samples, false));
    let _ = writeln!(s);
    s.push_str(&split_table(&ds.samples, true));
    let _ = writeln!(
        s,
        "Unseen validation areas: {}",
        m.unseen_valid_areas.join(", ")
    );
    let _ = writeln!(s, "Unseen test areas: {}", m.unseen_test_areas.join(", "));
    let _ = writeln!(s);
    s.push_str(&facts_table(&ds.samples));
    s
}

/// Colour for a depth value: near = warm, far = cool, no data = black.
fn colour(mm: u16) -> Rgb<u8> {
    if mm == 0 {
        return Rgb([0, 0, 0]);
    }
    let t = ((f64::from(mm) / 1000.0 - 0.4) / 2.6).clamp(0.0, 1.0);
    // Piecewise-linear ramp red -> yellow -> green -> cyan -> blue.
    let stops = [
        (1.0, 0.15, 0.1),
        (1.0, 0.85, 0.2),
        (0.3, 0.8, 0.3),
        (0.2, 0.7, 0.9),
        (0.15, 0.2, 0.7),
    ];
    let x = t * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    let mix = |p: f64, q: f64| ((p + (q - p) * f) * 255.0).round() as u8;
    Rgb([mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2)])
}

fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in text.split_whitespace() {
        if !cur.is_empty() && cur.len() + 1 + word.len() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

/// Picks up to `n` samples spread over classes and furniture, in a fixed order.
pub fn pick_for_sheet(samples: &[SampleRecord], n: usize) -> Vec<&SampleRecord> {
    // One queue per (class, furniture) in id order; take from each in turn, so the
    // sheet shows every class on every kind of furniture before it repeats any.
    let mut queues: Vec<std::collections::VecDeque<&SampleRecord>> = Class::ALL
        .iter()
        .flat_map(|&c| {
            FurnitureKind::ALL.iter().map(move |&k| {
                samples
                    .iter()
                    .filter(|r| r.label == c && r.furniture == k)
                    .collect()
            })
        })
        .collect();
    let mut out = Vec::with_capacity(n);
    while out.len() < n && queues.iter().any(|q| !q.is_empty()) {
        for q in queues.iter_mut() {
            if let Some(r) = q.pop_front()
                && out.len() < n
            {
                out.push(r);
            }
        }
    }
    out
}

/// Writes a contact sheet: a grid of half-resolution depth previews, each with its
/// id, label, metadata, instruction and context.
pub fn contact_sheet(ds: &Dataset, path: &Path, n: usize) -> Result<usize, DatasetError> {
    let picked = pick_for_sheet(&ds.samples, n);
    let cols = 4u32;
    let rows = (picked.len() as u32).div_ceil(cols).max(1);
    let (tw, th, text_h, pad) = (320u32, 240u32, 11 * 10u32, 8u32);
    let cell_w = tw + pad;
    let cell_h = th + text_h + pad;
    let mut img = RgbImage::from_pixel(
        cols * cell_w + pad,
        rows * cell_h + pad + 16,
        Rgb([24, 24, 28]),
    );
    draw_text(
        &mut img,
        pad,
        4,
        &format!(
            "{}  ({} samples; colour = depth 0.4 m red .. 3.0 m blue, black = no data)",
            ds.dir.display(),
            ds.samples.len()
        ),
        Rgb([230, 230, 230]),
    );
    for (k, rec) in picked.iter().enumerate() {
        let depth: DepthImage = ds.load_depth(rec)?;
        let (x0, y0) = (
            pad + (k as u32 % cols) * cell_w,
            16 + pad + (k as u32 / cols) * cell_h,
        );
        for y in 0..th {
            for x in 0..tw {
                // Nearest of the 2x2 block that has data, so small holes stay visible.
                let d = depth.get(x * 2, y * 2);
                img.put_pixel(x0 + x, y0 + y, colour(d));
            }
        }
        let mut lines = vec![
            format!(
                "{} {} [{}] {}",
                rec.id,
                rec.label.name(),
                rec.split.name(),
                rec.area_id
            ),
            format!(
                "cam {:.2} m tilt {:.2} rad target {:.2} m",
                rec.camera_height_m, rec.camera_tilt_rad, rec.target_height_m
            ),
            format!(
                "free {:.2}/{:.2} m, rule {}",
                rec.facts.free_square_m,
                rec.facts.space_needed_m,
                rec.label_clean.name()
            ),
        ];
        lines.extend(
            wrap(&format!("I: {}", rec.instruction), 40)
                .into_iter()
                .take(4),
        );
        lines.extend(wrap(&format!("C: {}", rec.context), 40).into_iter().take(3));
        for (j, line) in lines.iter().take(11).enumerate() {
            let fg = if j == 0 {
                Rgb([255, 220, 120])
            } else {
                Rgb([220, 220, 220])
            };
            draw_text(&mut img, x0, y0 + th + 4 + j as u32 * 10, line, fg);
        }
    }
    img.save(path).map_err(|e| {
        DatasetError::Depth(crate::error::DepthError::Write {
            path: path.to_path_buf(),
            error: e,
        })
    })?;
    Ok(picked.len())
}
