//! The support-plane estimate of target heights, on frames from the project's own
//! generator (whose scenes know the true heights).

use mmcgan::depth::DepthImage;
use mmcgan::geometry::Intrinsics;
use mmcgan::node::plane::estimate_support;

#[test]
fn estimates_generated_target_heights() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_mmcgan"))
        .args([
            "dataset",
            "synth",
            "--seed",
            "4243",
            "--samples",
            "80",
            // The frames this test's figures were measured on (README): the scenes
            // of the quota pairing at this seed.
            "--pairing",
            "quota",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let text = std::fs::read_to_string(out.join("samples.jsonl")).unwrap();
    let mut errs: Vec<(String, f64)> = Vec::new();
    let mut refused = 0;
    for line in text.lines() {
        let s: serde_json::Value = serde_json::from_str(line).unwrap();
        let img = DepthImage::read_png(&out.join(s["depth"].as_str().unwrap())).unwrap();
        let truth = s["target_height_m"].as_f64().unwrap();
        let r = estimate_support(
            &img.to_metres(),
            &Intrinsics::XTION,
            s["camera_height_m"].as_f64().unwrap(),
            s["camera_tilt_rad"].as_f64().unwrap(),
        );
        match r {
            Ok(fit) => errs.push((
                s["furniture"].as_str().unwrap().to_string(),
                fit.height_m - truth,
            )),
            Err(_) => refused += 1,
        }
    }
    let within = errs.iter().filter(|(_, e)| e.abs() <= 0.03).count();
    for kind in ["table", "desk", "shelf", "drawer"] {
        let k: Vec<f64> = errs
            .iter()
            .filter(|(f, _)| f == kind)
            .map(|(_, e)| *e)
            .collect();
        let ok = k.iter().filter(|e| e.abs() <= 0.03).count();
        println!(
            "{kind}: {ok} of {} within 3 cm; errors {:?}",
            k.len(),
            k.iter()
                .map(|e| (e * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
    }
    println!("{within} of {} within 3 cm, {refused} refused", errs.len());
    // Measured on this seed: every table and desk within 3 cm (errors under 5 mm),
    // 9 of 12 shelf and 19 of 21 drawer frames; the others took a neighbouring level.
    for (f, e) in &errs {
        if f == "table" || f == "desk" {
            assert!(e.abs() <= 0.03, "{f}: {e}");
        }
    }
    assert_eq!(refused, 0);
    assert!(
        within * 100 >= errs.len() * 85,
        "{within} of {}",
        errs.len()
    );
}
