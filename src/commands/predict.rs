//! `mmcgan predict`: one observation, one instruction, the four probabilities as JSON.

use anyhow::{Context, bail};

use mmcgan::depth::DepthImage;
use mmcgan::domain::furniture::FurnitureKind;
use mmcgan::geometry::Meta;
use mmcgan::measure::AreaMap;
use mmcgan::model::predictor::{Predictor, check_map};

use crate::cli::PredictArgs;

pub fn run(a: PredictArgs) -> anyhow::Result<()> {
    let p = Predictor::load_with(&a.models, &a.discriminator)
        .with_context(|| format!("loading the models in {}", a.models.display()))?;
    let c = p.extractor_config();
    let img = DepthImage::read_png_checked(&a.depth, c.frame_width, c.frame_height)
        .with_context(|| format!("reading the depth image {}", a.depth.display()))?;
    let meta = Meta {
        camera_height_m: a.camera_height,
        target_height_m: a.target_height,
        camera_angle_rad: a.camera_angle,
    };
    let map = match (&a.furniture, &a.area_size, a.reach) {
        (None, None, None) if a.clearance.is_none() && a.side_edges.is_none() => None,
        (Some(_), Some(size), Some(_)) if size.len() != 2 => {
            bail!("--area-size takes two extents, along and across the view (e.g. 0.45,0.53)")
        }
        (Some(_), Some(_), Some(_)) if a.side_edges.as_ref().is_some_and(|e| e.len() != 2) => {
            bail!("--side-edges takes two offsets, right and left (e.g. -0.75,0.25)")
        }
        (Some(f), Some(size), Some(reach)) => {
            let furniture = FurnitureKind::ALL
                .into_iter()
                .find(|k| k.name().eq_ignore_ascii_case(f.trim()))
                .with_context(|| format!("--furniture {f:?}: one of table, drawer, desk, shelf"))?;
            let map = AreaMap {
                furniture,
                size_m: [size[0], size[1]],
                clearance_m: a.clearance.unwrap_or(f64::INFINITY),
                reach_depth_m: reach,
                side_edges_m: a.side_edges.as_ref().map(|e| [e[0], e[1]]),
            };
            check_map(&map).context("--area-size, --clearance, --reach or --side-edges")?;
            Some(map)
        }
        _ => bail!(
            "the area's map entry needs --furniture, --area-size and --reach together (--clearance and --side-edges optional)"
        ),
    };
    // A model that reads the map takes the entry from the flags, or else from the areas
    // file: the area named by --area, or the one whose observation is this depth image.
    let mut map_source = map.as_ref().map(|_| "command line".to_string());
    let map = match map {
        Some(m) => Some(m),
        None if p.needs_map() || a.area.is_some() => {
            let file = mmcgan::config::load_areas(&a.areas).with_context(|| {
                format!(
                    "reading the areas file {} for the area's map entry",
                    a.areas.display()
                )
            })?;
            let depth = std::fs::canonicalize(&a.depth).ok();
            let found = file.areas.iter().find(|x| match &a.area {
                Some(id) => &x.id == id,
                None => {
                    depth.is_some()
                        && x.observation
                            .as_ref()
                            .and_then(|o| std::fs::canonicalize(&o.depth).ok())
                            == depth
                }
            });
            let Some(spec) = found else {
                bail!(
                    "the models in {} read the area's map entry: give --furniture, --area-size and --reach, or --area naming an area of {}{}",
                    a.models.display(),
                    a.areas.display(),
                    a.area
                        .as_ref()
                        .map_or(String::new(), |id| format!(" (it has no area {id:?})"))
                );
            };
            let m = spec.map().with_context(|| {
                format!(
                    "area {} of {} has no map entry: it needs size, reach and a furniture of table, drawer, desk or shelf",
                    spec.id,
                    a.areas.display()
                )
            })?;
            map_source = Some(format!("{} area {}", a.areas.display(), spec.id));
            Some(m)
        }
        None => None,
    };
    let area = p
        .area_feature(&img.to_metres(), meta, map.as_ref())
        .with_context(|| format!("extracting x_v from {}", a.depth.display()))?;
    let s = p.score(&a.instruction, &a.context, &[&area])?;
    let probs = s.probs[0];
    let class = mmcgan::domain::class::most_likely(&probs);
    let out = serde_json::json!({
        "probabilities": {"A1": probs[0], "A2": probs[1], "A3": probs[2], "A4": probs[3]},
        "predicted": format!("A{}", class + 1),
        "binarised_score": mmcgan::domain::class::suitability(&probs),
        "discriminator": p.chosen.part.method.name(),
        // E's own head, a diagnostic (D decides); reference scripts compare it.
        "extractor_probabilities": area.extractor_probs,
        "instruction": s.instruction,
        "context": s.context,
        "language_heads": s.language,
        "meta": meta,
        "map": map.as_ref().map(|m| serde_json::json!({
            "furniture": m.furniture.name(),
            "size_m": m.size_m,
            "clearance_m": m.clearance_m.is_finite().then_some(m.clearance_m),
            "reach_m": m.reach_depth_m,
            "from": map_source,
            "used": p.needs_map(),
        })),
        "models": p.dir.display().to_string(),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
