//! `mmcgan predict`: one observation, one instruction, the four probabilities as JSON.

use anyhow::Context;

use crate::cli::PredictArgs;
use mmcgan::depth::DepthImage;
use mmcgan::model::extractor::Meta;
use mmcgan::model::predictor::Predictor;

pub fn run(a: PredictArgs) -> anyhow::Result<()> {
    let p = Predictor::load(&a.models)
        .with_context(|| format!("loading the models in {}", a.models.display()))?;
    let c = p.extractor_config();
    let img = DepthImage::read_png_checked(&a.depth, c.frame_width, c.frame_height)
        .with_context(|| format!("reading the depth image {}", a.depth.display()))?;
    let meta = Meta {
        camera_height_m: a.camera_height,
        target_height_m: a.target_height,
        camera_angle_rad: a.camera_angle,
    };
    let area = p
        .area_feature(&img.to_metres(), meta)
        .with_context(|| format!("extracting x_v from {}", a.depth.display()))?;
    let s = p.score(&a.instruction, &a.context, &[&area])?;
    let probs = s.probs[0];
    let class = (0..4)
        .max_by(|&i, &j| probs[i].total_cmp(&probs[j]))
        .unwrap_or(0);
    let out = serde_json::json!({
        "probabilities": {"A1": probs[0], "A2": probs[1], "A3": probs[2], "A4": probs[3]},
        "predicted": format!("A{}", class + 1),
        "binarised_score": probs[0] + probs[1],
        // E's own head, a diagnostic (D decides); reference scripts compare it.
        "extractor_probabilities": area.extractor_probs,
        "instruction": s.instruction,
        "context": s.context,
        "meta": meta,
        "models": p.dir.display().to_string(),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
