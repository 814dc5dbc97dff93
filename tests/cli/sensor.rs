//! The synthetic Xtion frames against real Kinect/Xtion-class frames of
//! ../shared/data/depth-reference (present on the developers' machines and in CI).

use std::path::PathBuf;

use mmcgan::dataset::calibration::{self, FrameStats, comparison_table, frame_stats, summary};
use mmcgan::dataset::generate::{self, GenOptions, Preset};

/// The reference frames; the test fails, naming the directory, when they are missing:
/// a comparison without its reference must not pass.
fn reference_dir() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/depth-reference");
    assert!(
        p.is_dir(),
        "{} not found: this test needs ../shared/data beside the repository",
        p.display()
    );
    p
}

#[test]
fn synthetic_frames_match_the_real_sensor_statistics() {
    let dir = reference_dir();
    let real = calibration::load_reference(&dir).expect("reference frames");
    assert!(real.len() >= 5, "found {} reference frames", real.len());
    let real_stats: Vec<FrameStats> = calibration::reference_stats(&real)
        .into_iter()
        .map(|(_, s)| s)
        .collect();
    let mut opts = GenOptions::new(Preset::Paper, 11);
    opts.samples = 24;
    let plan = generate::plan(&opts).expect("plan");
    let synth: Vec<FrameStats> = plan
        .samples
        .iter()
        .map(|p| frame_stats(&generate::render(&plan.catalog, p, &opts)))
        .collect();
    println!("{}", comparison_table(&real_stats, &synth));

    let med = |s: &[FrameStats], f: fn(&FrameStats) -> f64| summary(s, f).0;
    let ratio = |f: fn(&FrameStats) -> f64| med(&synth, f) / med(&real_stats, f);
    // Disparity quantization is a property of the sensor: it must agree closely.
    let q = ratio(|s| s.quant_mm_per_m2);
    assert!((0.9..1.1).contains(&q), "quantization ratio {q}");
    // Noise on flat surfaces, near and far.
    let near = ratio(|s| s.plane_rms_near_mm);
    let far = ratio(|s| s.plane_rms_far_mm);
    assert!((0.67..1.5).contains(&near), "near noise ratio {near}");
    assert!((0.67..1.5).contains(&far), "far noise ratio {far}");
    // Holes: a similar share of the frame, mostly blobs at depth edges. The real
    // frames are whole rooms, ours close-ups of furniture, so the bands are wider.
    let inv = ratio(|s| s.invalid_fraction);
    assert!((0.4..2.0).contains(&inv), "invalid fraction ratio {inv}");
    assert!(med(&synth, |s| s.blob_share) > 0.85);
    assert!(med(&synth, |s| s.edge_hole_share) > 0.8);
    let regions = ratio(|s| s.holes_per_mpx);
    assert!(
        (0.33..3.0).contains(&regions),
        "hole regions ratio {regions}"
    );
}

/// The ideal sensor keeps the scene and drops the faults: the same frames with far
/// fewer holes (projector shadows stay), flat surfaces without noise, no quantization.
#[test]
fn the_ideal_sensor_drops_noise_and_holes_but_keeps_the_scene() {
    use mmcgan::dataset::sensor::XtionModel;
    let mut opts = GenOptions::new(Preset::Paper, 11);
    opts.samples = 12;
    let plan = generate::plan(&opts).expect("plan");
    let ideal = GenOptions {
        sensor: XtionModel::by_name("ideal").expect("ideal"),
        ..opts.clone()
    };
    assert!(XtionModel::by_name("perfect").is_none());
    let stats = |o: &GenOptions| -> Vec<FrameStats> {
        plan.samples
            .iter()
            .map(|p| frame_stats(&generate::render(&plan.catalog, p, o)))
            .collect()
    };
    let (real, clean) = (stats(&opts), stats(&ideal));
    let med = |s: &[FrameStats], f: fn(&FrameStats) -> f64| summary(s, f).0;
    let holes = (
        med(&real, |s| s.invalid_fraction),
        med(&clean, |s| s.invalid_fraction),
    );
    assert!(holes.1 < 0.5 * holes.0, "invalid fraction {holes:?}");
    let rms = (
        med(&real, |s| s.plane_rms_near_mm),
        med(&clean, |s| s.plane_rms_near_mm),
    );
    assert!(rms.1 < 0.25 * rms.0, "near plane RMS {rms:?}");
}
