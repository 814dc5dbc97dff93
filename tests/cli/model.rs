//! The learning side end to end through the command line: `train` writes a model
//! directory that is reproducible and checked on load, `predict` answers or names the
//! bad input, `eval` runs the protocol and writes its tables.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::common::{run, small_dataset, text};

/// Tiny settings: the real networks, a few epochs.
fn train_into(out: &Path) -> std::process::Output {
    train_with(out, &[])
}

/// [`train_into`] with more flags.
fn train_with(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "train",
        "--data",
        small_dataset().to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--corpus-sentences",
        "3000",
        "--extractor-epochs",
        "2",
        "--epochs",
        "3",
        "--trials",
        "2",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    run(&args)
}

fn models() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tmp");
        let out = tmp.path().join("m");
        let o = train_into(&out);
        assert!(o.status.success(), "train failed: {}", text(&o));
        (tmp, out)
    })
    .1
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).expect("read"))
        .expect("json")
}

#[test]
fn training_is_reproducible_and_recorded() {
    let a = manifest(models());
    let tmp = tempfile::tempdir().expect("tmp");
    let again = tmp.path().join("m2");
    let o = train_into(&again);
    assert!(o.status.success(), "{}", text(&o));
    let b = manifest(&again);
    // Same seed, another process: byte-identical weights.
    assert_eq!(a["files"], b["files"]);
    for name in [
        "pvdm.safetensors",
        "extractor.safetensors",
        "discriminator.safetensors",
    ] {
        let f = &a["files"][name];
        assert_eq!(f["sha256"].as_str().expect("sha").len(), 64, "{name}");
    }
    let d = &a["discriminator"];
    assert_eq!(d["method"], "cgan");
    assert_eq!(d["structure"], 4);
    // A CGAN's manifest says how much the game took part in the D it keeps.
    let g = &d["adversarial"];
    assert_eq!(
        (g["fake_share"].as_f64(), g["lambda"].as_f64()),
        (Some(0.5), Some(0.2)),
        "{g}"
    );
    assert!(
        g["source_acc"]
            .as_f64()
            .is_some_and(|v| (0.0..=1.0).contains(&v)),
        "{g}"
    );
    assert!(g["fake_spread"].as_f64().is_some_and(|v| v > 0.0), "{g}");
    assert_eq!(d["trials"].as_array().expect("trials").len(), 2);
    assert!(a["command"].as_str().expect("command").contains("train"));
    assert!(a["dataset"]["samples_sha256"].is_string());
    // Refuses to overwrite without --force.
    let o = train_into(&again);
    assert!(!o.status.success());
    assert!(text(&o).contains("--force"), "{}", text(&o));
    assert!(
        a.get("front_dataset").is_none(),
        "one data set trained every part"
    );

    // --reuse takes PV-DM and E as they are; the manifest names where they learnt
    // when that is not D's data set (here: the standard split, D on unseen areas),
    // and not when it is.
    let reuse = |out: &Path, splitting: &str| {
        train_with(
            out,
            &[
                "--reuse",
                models().to_str().expect("utf-8"),
                "--splitting",
                splitting,
                "--method",
                "baseline",
            ],
        )
    };
    let unseen = tmp.path().join("unseen");
    let o = reuse(&unseen, "unseen-areas");
    assert!(o.status.success(), "{}", text(&o));
    let u = manifest(&unseen);
    for name in ["pvdm.safetensors", "extractor.safetensors"] {
        assert_eq!(u["files"][name], a["files"][name], "{name}");
    }
    assert_eq!(u["front_dataset"], a["dataset"], "{u}");
    assert_eq!(u["dataset"]["splitting"], "unseen-areas");
    let same = tmp.path().join("same");
    let o = reuse(&same, "standard");
    assert!(o.status.success(), "{}", text(&o));
    assert!(manifest(&same).get("front_dataset").is_none());
    assert!(
        manifest(&same)["discriminator"]
            .get("adversarial")
            .is_none(),
        "the baseline has no game"
    );

    // --retrain-extractor keeps PV-DM and E's configuration but trains E here: a new
    // E, and the manifest says it learnt on this data set and splitting (not where the
    // reused one did). The reused E's configuration and target are not the defaults,
    // so that taking them from the flags instead would show.
    let shaped = tmp.path().join("shaped");
    let o = train_with(
        &shaped,
        &[
            "--kind-head",
            "--extractor-target",
            "vision",
            "--method",
            "baseline",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let a = manifest(&shaped);
    assert_eq!(a["extractor"]["config"]["kind_head"], true);
    let fresh = tmp.path().join("fresh");
    let o = train_with(
        &fresh,
        &[
            "--reuse",
            shaped.to_str().expect("utf-8"),
            "--retrain-extractor",
            "--splitting",
            "unseen-areas",
            "--method",
            "baseline",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let r = manifest(&fresh);
    assert_eq!(
        r["files"]["pvdm.safetensors"],
        a["files"]["pvdm.safetensors"]
    );
    assert_ne!(
        r["files"]["extractor.safetensors"],
        a["files"]["extractor.safetensors"]
    );
    assert_eq!(r["extractor"]["config"], a["extractor"]["config"]);
    assert_eq!(r["extractor"]["training"]["target"], "vision");
    assert_eq!(
        r["extractor"]["training"]["lr"],
        a["extractor"]["training"]["lr"]
    );
    assert!(r.get("front_dataset").is_none(), "{r}");
    assert_eq!(r["dataset"]["splitting"], "unseen-areas");
    // Without --reuse there is nothing to keep: refused by the parser.
    let o = train_with(&tmp.path().join("alone"), &["--retrain-extractor"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--reuse"), "{}", text(&o));
}

fn predict(models: &Path, depth: &Path, extra: &[&str]) -> std::process::Output {
    predict_with(models, depth, "Put the mug on the table.", extra)
}

fn predict_with(
    models: &Path,
    depth: &Path,
    instruction: &str,
    extra: &[&str],
) -> std::process::Output {
    predict_command(models, depth, instruction, extra)
        .output()
        .expect("run mmcgan")
}

/// [`predict_with`]'s command, not yet run (for a test that sets its stdout).
fn predict_command(
    models: &Path,
    depth: &Path,
    instruction: &str,
    extra: &[&str],
) -> std::process::Command {
    let mut args = vec![
        "predict",
        "--models",
        models.to_str().expect("utf-8"),
        "--depth",
        depth.to_str().expect("utf-8"),
        "--camera-height",
        "1.0",
        "--target-height",
        "0.7",
        "--camera-angle",
        "-0.6",
        "--instruction",
        instruction,
    ];
    args.extend_from_slice(extra);
    let mut c = crate::common::bin();
    c.args(args);
    c
}

fn a_depth_image() -> PathBuf {
    let ds = small_dataset();
    let first = std::fs::read_to_string(ds.join("samples.jsonl")).expect("read");
    let rec: serde_json::Value =
        serde_json::from_str(first.lines().next().expect("line")).expect("json");
    ds.join(rec["depth"].as_str().expect("depth"))
}

#[test]
fn predict_prints_probabilities_and_names_bad_input() {
    let m = models();
    let o = predict(
        m,
        &a_depth_image(),
        &["--context", "The robot holds a mug."],
    );
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let p = &v["probabilities"];
    let sum: f64 = ["A1", "A2", "A3", "A4"]
        .iter()
        .map(|k| p[k].as_f64().expect("p"))
        .sum();
    assert!((sum - 1.0).abs() < 1e-4, "{v}");
    assert!(v["predicted"].as_str().expect("class").starts_with('A'));
    // Without a context the default one is used, and said.
    let o = predict(m, &a_depth_image(), &[]);
    assert!(
        text(&o).contains("The robot is holding the object."),
        "{}",
        text(&o)
    );

    let o = predict(m, Path::new("/nonexistent/depth.png"), &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("/nonexistent/depth.png"), "{}", text(&o));

    let tmp = tempfile::tempdir().expect("tmp");
    let small = tmp.path().join("small.png");
    mmcgan::depth::DepthImage::new(64, 48, vec![1000; 64 * 48])
        .expect("img")
        .write_png(&small)
        .expect("write");
    let o = predict(m, &small, &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("64x48"), "{}", text(&o));

    let o = run(&[
        "predict",
        "--models",
        m.to_str().expect("utf-8"),
        "--depth",
        a_depth_image().to_str().expect("utf-8"),
        "--camera-height",
        "NaN",
        "--target-height",
        "0.7",
        "--camera-angle",
        "-0.6",
        "--instruction",
        "Put it away.",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("camera height"), "{}", text(&o));

    let o = predict_with(m, &a_depth_image(), "   ", &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("instruction is empty"), "{}", text(&o));
    let long = "put ".repeat(2000);
    let o = predict_with(m, &a_depth_image(), &long, &[]);
    assert!(text(&o).contains("more than 4096"), "{}", text(&o));

    // A reader that has gone (`mmcgan predict ... | head -c 0`) ends the command as it
    // ends cat: by SIGPIPE, without a panic. The pipe's reader is closed before the
    // command starts, so its first write always finds it gone.
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let o = predict_command(m, &a_depth_image(), "Put the mug on the table.", &[])
        .stdout(writer)
        .output()
        .expect("run mmcgan");
    assert_eq!(
        o.status.signal(),
        Some(libc::SIGPIPE),
        "{:?}: {}",
        o.status,
        text(&o)
    );
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
}

#[test]
fn damaged_model_directories_are_refused_by_name() {
    let tmp = tempfile::tempdir().expect("tmp");
    let copy = |name: &str| {
        let d = tmp.path().join(name);
        std::fs::create_dir_all(&d).expect("mkdir");
        for f in std::fs::read_dir(models()).expect("ls") {
            let f = f.expect("entry").path();
            std::fs::copy(&f, d.join(f.file_name().expect("name"))).expect("copy");
        }
        d
    };
    let d = copy("truncated");
    let f = d.join("discriminator.safetensors");
    let bytes = std::fs::read(&f).expect("read");
    std::fs::write(&f, &bytes[..bytes.len() - 100]).expect("write");
    let o = predict(&d, &a_depth_image(), &[]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("discriminator.safetensors has"),
        "{}",
        text(&o)
    );

    let d = copy("missing");
    std::fs::remove_file(d.join("extractor.safetensors")).expect("rm");
    let o = predict(&d, &a_depth_image(), &[]);
    assert!(text(&o).contains("extractor.safetensors"), "{}", text(&o));

    // Same size, one weight changed: only the checksum can tell.
    let d = copy("altered");
    let f = d.join("discriminator.safetensors");
    let mut bytes = std::fs::read(&f).expect("read");
    let k = bytes.len() - 10;
    bytes[k] ^= 0x40;
    std::fs::write(&f, &bytes).expect("write");
    let o = predict(&d, &a_depth_image(), &[]);
    assert!(text(&o).contains("sha256"), "{}", text(&o));

    // A calibration bias no fit would give is refused, not applied.
    let d = copy("badbias");
    let mut m = manifest(&d);
    m["calibration"]["bias"] = serde_json::json!([50.0, 0.0, 0.0, -50.0]);
    std::fs::write(d.join("manifest.json"), m.to_string()).expect("write");
    let o = predict(&d, &a_depth_image(), &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("calibration bias"), "{}", text(&o));

    let d = copy("nomanifest");
    std::fs::remove_file(d.join("manifest.json")).expect("rm");
    let o = predict(&d, &a_depth_image(), &[]);
    assert!(text(&o).contains("manifest.json"), "{}", text(&o));
}

#[test]
fn a_discriminator_measured_otherwise_is_refused() {
    use serde_json::json;
    /// A manifest key set to a value, or removed.
    type Edit<'a> = (&'a str, Option<serde_json::Value>);
    // The shipped D reads free space measured on this build's grid cell and pixel
    // stride. A manifest that names another, or none (models from before they were
    // recorded measured on 2 cm cells, every second pixel), has the same input widths,
    // so only the record can tell: it must not load.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let tmp = tempfile::tempdir().expect("tmp");
    let copy = |name: &str, edits: &[Edit]| {
        let d = tmp.path().join(name);
        std::fs::create_dir_all(&d).expect("mkdir");
        for f in std::fs::read_dir(&shipped).expect("ls") {
            let f = f.expect("entry").path();
            if f.is_file() {
                std::fs::copy(&f, d.join(f.file_name().expect("name"))).expect("copy");
            }
        }
        let mut m = manifest(&d);
        for (key, value) in edits {
            match value {
                Some(v) => m[*key] = v.clone(),
                None => {
                    m.as_object_mut().expect("object").remove(*key);
                }
            }
        }
        std::fs::write(d.join("manifest.json"), m.to_string()).expect("write");
        d
    };
    let shipped_m = manifest(&shipped);
    let shipped_cell = shipped_m["map_cell_m"]
        .as_f64()
        .expect("the shipped manifest names its cell");
    let shipped_stride = shipped_m["map_stride_px"]
        .as_u64()
        .expect("the shipped manifest names its stride");
    assert_eq!(
        (shipped_cell, shipped_stride),
        (
            mmcgan::measure::CELL_M,
            u64::from(mmcgan::measure::GRID_STRIDE_PX)
        ),
        "the shipped D is not on this build's grid"
    );
    // The shipped models read the area's map entry: the default file's first area.
    let area = ["--area", "table-1/near-left"];
    let o = predict(&copy("same", &[]), &a_depth_image(), &area);
    assert!(o.status.success(), "{}", text(&o));
    let cases: [(&str, &[Edit], &str); 4] = [
        (
            "coarse",
            &[("map_cell_m", Some(json!(0.02)))],
            "measured on 2 cm cells at a pixel stride of 1, and this build measures on 1 cm cells at a stride of 1",
        ),
        (
            "every-second-pixel",
            &[("map_stride_px", Some(json!(2)))],
            "measured on 1 cm cells at a pixel stride of 2, and this build measures on 1 cm cells at a stride of 1",
        ),
        (
            // What the models shipped before the stride was recorded wrote.
            "stride-unrecorded",
            &[("map_stride_px", None)],
            "measured on 1 cm cells at a pixel stride of 2 (the stride not recorded",
        ),
        (
            "unnamed",
            &[("map_cell_m", None), ("map_stride_px", None)],
            "measured on 2 cm cells at a pixel stride of 2 (neither recorded",
        ),
    ];
    for (name, edits, message) in cases {
        let o = predict(&copy(name, edits), &a_depth_image(), &area);
        assert!(!o.status.success(), "{name}: {}", text(&o));
        assert!(text(&o).contains(message), "{name}: {}", text(&o));
    }
    // The other constants that shape D's inputs (the rule's thresholds, the
    // measurement's bands, the catalogue) are recorded too: the shipped record is this
    // build's, one changed value is refused by name, and a manifest from before the
    // record loads as it did.
    let now = serde_json::to_value(mmcgan::model::predictor::input_constants()).expect("json");
    assert_eq!(
        shipped_m["input_constants"], now,
        "the shipped manifest does not record this build's input constants: {now:#}"
    );
    let mut other = now.clone();
    other["rule.head_room_m"] = json!(0.06);
    let o = predict(
        &copy("head-room", &[("input_constants", Some(other))]),
        &a_depth_image(),
        &area,
    );
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("other input constants: rule.head_room_m 0.06 (this build 0.05)"),
        "{}",
        text(&o)
    );
    let o = predict(
        &copy("unrecorded", &[("input_constants", None)]),
        &a_depth_image(),
        &area,
    );
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn an_extractor_measured_on_another_grid_is_not_reused() {
    // E's plane features are free space measured on the grid; a manifest written with
    // --reuse records this build's grid, so a reused E measured otherwise must be
    // refused there, not passed on under the wrong record.
    let tmp = tempfile::tempdir().expect("tmp");
    let first = tmp.path().join("first");
    let o = train_with(&first, &["--plane-features", "--method", "baseline"]);
    assert!(o.status.success(), "{}", text(&o));
    let mut m = manifest(&first);
    assert_eq!(m["extractor"]["config"]["plane_features"], true);
    m.as_object_mut().expect("object").remove("map_stride_px");
    std::fs::write(first.join("manifest.json"), m.to_string()).expect("write");
    let again = tmp.path().join("again");
    let o = train_with(
        &again,
        &[
            "--reuse",
            first.to_str().expect("utf-8"),
            "--method",
            "baseline",
        ],
    );
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains(
            "reads plane features measured on 1 cm cells at a pixel stride of 2 (the stride not recorded"
        ),
        "{}",
        text(&o)
    );
    assert!(!again.join("manifest.json").exists());
    assert!(text(&o).contains("--retrain-extractor"), "{}", text(&o));
    // Training E again keeps only its configuration and PV-DM, so nothing measured on
    // the old grid is left: accepted, and recorded on this build's grid.
    let o = train_with(
        &again,
        &[
            "--reuse",
            first.to_str().expect("utf-8"),
            "--retrain-extractor",
            "--method",
            "baseline",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let r = manifest(&again);
    assert_eq!(r["extractor"]["config"]["plane_features"], true);
    assert_eq!(
        r["map_stride_px"].as_u64(),
        Some(u64::from(mmcgan::measure::GRID_STRIDE_PX))
    );
}

/// `mmcgan eval` on the small data set with two-epoch trials.
fn eval(out: &Path, trials: &str, parts: &str, extra: &[&str]) -> std::process::Output {
    eval_of(models(), small_dataset(), out, trials, parts, extra)
}

/// [`eval`] of other models on another data set.
fn eval_of(
    models: &Path,
    data: &Path,
    out: &Path,
    trials: &str,
    parts: &str,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "eval",
        "--models",
        models.to_str().expect("utf-8"),
        "--data",
        data.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--trials",
        trials,
        "--epochs",
        "2",
        "--parts",
        parts,
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn eval_runs_the_protocol_and_writes_the_tables() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("report");
    let o = eval(&out, "2", "results,structures", &["--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("report.md")).expect("md");
    for want in [
        "tab:results",
        "tab:results2",
        "tab:conf",
        "Binarised",
        "| CGAN |",
        "| WGAN-GP |",
        "| Baseline |",
        "critic steps per G step",
    ] {
        assert!(md.contains(want), "{want} missing from\n{md}");
    }
    let lines = std::fs::read_to_string(out.join("trials.jsonl")).expect("jsonl");
    // A header, then 20 configurations of tab:results (five methods, four inputs)
    // and 15 more structures, two trials each.
    assert_eq!(lines.lines().count(), 1 + 2 * (20 + 15));
    // Resuming with everything done trains nothing and gives the same tables.
    let o = eval(&out, "2", "results,structures", &["--resume"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("resuming: 70 finished trials"),
        "{}",
        text(&o)
    );
    let again = std::fs::read_to_string(out.join("report.md")).expect("md");
    let tables = |m: &str| {
        m.lines()
            .filter(|l| l.starts_with('|'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(tables(&md), tables(&again));

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("json"))
            .expect("parse");
    assert_eq!(json["standard"].as_array().expect("cells").len(), 35);
    for png in ["confusion.png", "cgan-losses.png", "cgan-accuracy.png"] {
        let img = image::open(out.join(png)).expect(png);
        assert!(img.width() > 100, "{png}");
    }
    // Asking for three trials with --report-only shows the two there are.
    let o = eval(&out, "3", "results", &["--resume", "--report-only"]);
    assert!(o.status.success(), "{}", text(&o));
    let partial = std::fs::read_to_string(out.join("report.md")).expect("md");
    assert!(partial.contains("(n=2)"), "{partial}");
    let o = run(&[
        "eval", "--models", "m", "--data", "d", "--out", "o", "--parts", "tables",
    ]);
    assert!(text(&o).contains("unknown part"), "{}", text(&o));

    // --only runs the cells it names, and no others.
    let few = tmp.path().join("few");
    let only = ["--only", "baseline:I+C+V:1,cgan:I:4", "--quiet"];
    let o = eval(&few, "2", "results,structures", &only);
    assert!(o.status.success(), "{}", text(&o));
    let lines = std::fs::read_to_string(few.join("trials.jsonl")).expect("jsonl");
    assert_eq!(lines.lines().count(), 1 + 2 * 2, "{lines}");
    // A malformed cell, and one the parts do not hold (I alone is a structure (4)
    // row), are refused by name.
    for (cell, why) in [
        ("baseline:I+C+V:9", "METHOD:INPUTS:STRUCTURE"),
        ("baseline:I:1", "not a cell of --parts"),
    ] {
        let o = eval(&tmp.path().join("bad"), "2", "results", &["--only", cell]);
        assert!(!o.status.success(), "{cell}");
        assert!(text(&o).contains(why), "{cell}: {}", text(&o));
    }
}

#[test]
fn eval_refuses_a_journal_or_an_extractor_of_another_grid() {
    // The journal's extractor digest does not cover where the plane features were
    // measured, so the header names the grid; a journal from before it did may hold
    // trials measured on 2 cm cells and must not be resumed into this build's tables.
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("report");
    let only = ["--only", "baseline:I+C+V:4", "--quiet"];
    let o = eval(&out, "1", "results", &only);
    assert!(o.status.success(), "{}", text(&o));
    let journal = out.join("trials.jsonl");
    let lines = std::fs::read_to_string(&journal).expect("jsonl");
    let (first, rest) = lines.split_once('\n').expect("a header line");
    let mut header: serde_json::Value = serde_json::from_str(first).expect("header");
    assert_eq!(
        header["header"]["map_cell_m"].as_f64(),
        Some(mmcgan::measure::CELL_M),
        "{header}"
    );
    assert_eq!(
        header["header"]["map_stride_px"].as_u64(),
        Some(u64::from(mmcgan::measure::GRID_STRIDE_PX)),
        "{header}"
    );
    let resumed = [&["--resume"][..], &only[..]].concat();
    let o = eval(&out, "1", "results", &resumed);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("resuming: 1 finished trials"),
        "{}",
        text(&o)
    );
    for key in ["map_cell_m", "map_stride_px"] {
        header["header"]
            .as_object_mut()
            .expect("object")
            .remove(key);
    }
    std::fs::write(&journal, format!("{header}\n{rest}")).expect("write");
    let o = eval(&out, "1", "results", &resumed);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("before journals recorded the measurement grid"),
        "{}",
        text(&o)
    );

    // Models whose frozen E reads plane features measured on another grid are refused
    // before any trial is trained (D and the map features are made afresh per trial).
    let coarse = tmp.path().join("coarse");
    let o = train_with(&coarse, &["--plane-features", "--method", "baseline"]);
    assert!(o.status.success(), "{}", text(&o));
    let mut m = manifest(&coarse);
    m["map_cell_m"] = serde_json::json!(0.02);
    std::fs::write(coarse.join("manifest.json"), m.to_string()).expect("write");
    let o = run(&[
        "eval",
        "--models",
        coarse.to_str().expect("utf-8"),
        "--data",
        small_dataset().to_str().expect("utf-8"),
        "--out",
        tmp.path().join("coarse-report").to_str().expect("utf-8"),
        "--trials",
        "1",
        "--epochs",
        "2",
        "--parts",
        "results",
        "--only",
        "baseline:I+C+V:4",
    ]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("measured on 2 cm cells"), "{}", text(&o));
    assert!(text(&o).contains("--retrain-extractor"), "{}", text(&o));
    assert!(
        !tmp.path()
            .join("coarse-report")
            .join("trials.jsonl")
            .exists()
    );
}

#[test]
fn probes_calibration_and_the_geometric_baseline_on_a_small_set() {
    // Training calibrates: the manifest holds a finite temperature and the diagram.
    let m = manifest(models());
    let t = m["calibration"]["temperature"]
        .as_f64()
        .expect("temperature");
    assert!(t.is_finite() && t > 0.0, "{m}");
    assert!(models().join("reliability.png").exists());

    // `calibrate` refits it into a copy, and refuses another data set.
    let tmp = tempfile::tempdir().expect("tmp");
    let copy = tmp.path().join("m");
    std::fs::create_dir_all(&copy).expect("mkdir");
    for e in std::fs::read_dir(models()).expect("ls") {
        let e = e.expect("entry");
        std::fs::copy(e.path(), copy.join(e.file_name())).expect("copy");
    }
    std::fs::remove_file(copy.join("reliability.png")).expect("rm");
    let data = small_dataset().to_str().expect("utf-8");
    let o = run(&[
        "calibrate",
        "--models",
        copy.to_str().expect("utf-8"),
        "--data",
        data,
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("test ECE"), "{}", text(&o));
    assert!(copy.join("reliability.png").exists());
    assert_eq!(manifest(&copy)["calibration"], m["calibration"]);
    let other = tmp.path().join("other");
    let o = run(&[
        "dataset",
        "synth",
        "--out",
        other.to_str().expect("utf-8"),
        "--seed",
        "9",
        "--samples",
        "12",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&[
        "calibrate",
        "--models",
        copy.to_str().expect("utf-8"),
        "--data",
        other.to_str().expect("utf-8"),
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("not the data set the models were trained on"),
        "{}",
        text(&o)
    );

    // `score` gives the node's answers on any data set's splits: on the training
    // data set its calibrated test accuracy is the one calibration recorded; another
    // data set is scored too and said to be new to the models.
    let score = |data: &str, splitting: &str| {
        run(&[
            "score",
            "--models",
            copy.to_str().expect("utf-8"),
            "--data",
            data,
            "--splitting",
            splitting,
        ])
    };
    let o = score(data, "standard");
    assert!(o.status.success(), "{}", text(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).expect("score json");
    assert_eq!(js["trained_on_this_data_set"], true);
    let recorded = m["calibration"]["test_accuracy"][1]
        .as_f64()
        .expect("recorded");
    let scored = js["test"]["calibrated"]["accuracy"]
        .as_f64()
        .expect("scored");
    assert!(
        (recorded - scored).abs() < 1e-9,
        "{recorded} against {scored}"
    );
    let own = m["calibration"]["test_accuracy"][0].as_f64().expect("own");
    assert!((js["test"]["d"]["accuracy"].as_f64().expect("d") - own).abs() < 1e-9);
    // The breakdowns count every test sample: once per new-or-seen instruction, and
    // at least once among the factors (a sample may record several).
    let n = js["test"]["calibrated"]["samples"].as_u64().expect("n");
    let v = &js["test"]["verbatim"];
    let count = |k: &str| v[k]["samples"].as_u64().expect("count");
    assert_eq!(
        count("instruction_seen") + count("instruction_new"),
        n,
        "{v}"
    );
    assert_eq!(count("pair_seen") + count("pair_new"), n, "{v}");
    let by = js["test"]["by_reason"].as_object().expect("by reason");
    let counted: u64 = by.values().map(|t| t["samples"].as_u64().expect("n")).sum();
    assert!(counted >= n && !by.is_empty(), "{by:?}");
    // Binarised as the paper does (by the sum) and by the top class's side: the two
    // figures calibration recorded, and D's record keeps the first too.
    for (key, recorded) in [
        ("binarised_accuracy", "test_binarised_sum_accuracy"),
        ("binarised_accuracy_by_top_class", "test_binarised_accuracy"),
    ] {
        let r = m["calibration"][recorded][1].as_f64().expect(recorded);
        let s = js["test"]["calibrated"][key].as_f64().expect(key);
        assert!((r - s).abs() < 1e-9, "{key}: {r} against {s}");
    }
    let sum = m["discriminator"]["test_binarised_sum_acc"]
        .as_f64()
        .expect("D's binarised by the sum");
    assert!((0.0..=1.0).contains(&sum), "{sum}");
    let conf = js["test"]["d"]["confusion"].as_array().expect("confusion");
    let n: u64 = conf
        .iter()
        .flat_map(|r| r.as_array().expect("row"))
        .map(|c| c.as_u64().expect("count"))
        .sum();
    assert_eq!(n, js["test"]["d"]["samples"].as_u64().expect("samples"));
    let o = score(other.to_str().expect("utf-8"), "standard");
    assert!(o.status.success(), "{}", text(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).expect("score json");
    assert_eq!(js["trained_on_this_data_set"], false);
    let o = score(data, "unseen-areas");
    assert!(o.status.success(), "{}", text(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).expect("score json");
    assert_eq!(js["same_splitting_as_training"], false, "{js}");
    let o = score(data, "diagonal");
    assert!(!o.status.success());
    assert!(text(&o).contains("unknown splitting"), "{}", text(&o));

    // Probes: one row per fact, accuracies in [0, 1]; the instruction's furniture
    // word is carried well above the majority rate even by this tiny PV-DM.
    let json = tmp.path().join("probes.json");
    let o = run(&[
        "probe",
        "--models",
        copy.to_str().expect("utf-8"),
        "--data",
        data,
        "--json",
        json.to_str().expect("utf-8"),
        "--features-out",
        tmp.path().join("x_real").to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
    let rows = rows.as_array().expect("array");
    assert_eq!(rows.len(), 9);
    // x_real for outside learners: one row of three blocks per sample, and the
    // split lists cover every sample once.
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("x_real.json")).expect("read"),
    )
    .expect("json");
    let (rows_n, cols) = (
        meta["rows"].as_u64().expect("rows") as usize,
        meta["columns"].as_u64().expect("columns") as usize,
    );
    let bytes = std::fs::metadata(tmp.path().join("x_real.f32"))
        .expect("f32")
        .len() as usize;
    assert_eq!(bytes, 4 * rows_n * cols);
    let split_total: usize = ["train", "valid", "test"]
        .iter()
        .map(|s| meta[*s].as_array().expect("split").len())
        .sum();
    assert_eq!(split_total, rows_n);
    for r in rows {
        let a = r["accuracy"].as_f64().expect("accuracy");
        assert!((0.0..=1.0).contains(&a), "{r}");
    }
    assert!(
        text(&o).contains("| x_inst | named furniture (or none) |"),
        "{}",
        text(&o)
    );

    // The geometric baseline: both splits reported; the per-sample feature files have
    // a row per sample, its id and the values (12 each).
    let plane = tmp.path().join("plane.csv");
    let map = tmp.path().join("map.csv");
    let samples = std::fs::read_to_string(small_dataset().join("samples.jsonl"))
        .expect("samples")
        .lines()
        .count();
    let o = run(&[
        "geometric",
        "--data",
        data,
        "--plane-features-out",
        plane.to_str().expect("utf-8"),
        "--map-features-out",
        map.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(
        out.contains("geometric baseline, valid") && out.contains("geometric baseline, test"),
        "{out}"
    );
    for (csv, width) in [
        (&plane, mmcgan::measure::PLANE_FEATURES),
        (&map, mmcgan::measure::MAP_FEATURES),
    ] {
        let text = std::fs::read_to_string(csv).expect("csv");
        let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), samples, "{}", csv.display());
        assert!(
            rows.iter()
                .all(|r| r.len() == 1 + width && r[0].starts_with('s'))
        );
        // Every value parses and is finite and small (one-hots, shares, sides / 0.6 m,
        // extents and reach in m).
        assert!(
            rows.iter()
                .flat_map(|r| &r[1..])
                .all(|v| { v.parse::<f32>().is_ok_and(|x| (0.0..=2.0).contains(&x)) })
        );
    }
    // The map entry's one-hot names the kind in view.
    let first = std::fs::read_to_string(&map).expect("csv");
    let cells: Vec<f32> = first
        .lines()
        .next()
        .expect("row")
        .split(',')
        .skip(1)
        .map(|v| v.parse().expect("number"))
        .collect();
    assert_eq!(cells[..4].iter().sum::<f32>(), 1.0);
    // The free square with the flat holes counted occupied is never larger than the
    // one with every hole free (values 10 and 13).
    for line in first.lines() {
        let v: Vec<f32> = line
            .split(',')
            .skip(1)
            .map(|v| v.parse().expect("number"))
            .collect();
        assert!(v[12] <= v[9], "{line}");
    }

    // The rule on the true facts scores exactly the share of labels the noise left
    // alone, split by split; the verdicts file has a row of six values per sample.
    let json = tmp.path().join("oracle.json");
    let verdicts = tmp.path().join("verdicts.csv");
    let o = run(&[
        "geometric",
        "--data",
        data,
        "--oracle",
        "true-facts",
        "--json",
        json.to_str().expect("utf-8"),
        "--verdicts-out",
        verdicts.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parse");
    let records: Vec<serde_json::Value> =
        std::fs::read_to_string(small_dataset().join("samples.jsonl"))
            .expect("samples")
            .lines()
            .map(|l| serde_json::from_str(l).expect("record"))
            .collect();
    for r in results.as_array().expect("splits") {
        let split = r["split"].as_str().expect("split");
        let (clean, n) = records
            .iter()
            .filter(|s| s["split"] == split)
            .fold((0, 0), |(c, n), s| {
                (c + usize::from(s["label"] == s["label_clean"]), n + 1)
            });
        assert_eq!(r["samples"], n, "{split}");
        let acc = r["accuracy"].as_f64().expect("accuracy");
        assert!(
            (acc - clean as f64 / n as f64).abs() < 1e-9,
            "{split}: {acc} against {clean} of {n} clean labels"
        );
    }
    let rows = std::fs::read_to_string(&verdicts).expect("csv");
    assert_eq!(rows.lines().count(), samples);
    assert!(rows.lines().all(|l| l.split(',').count() == 7), "{rows}");
    let o = run(&["geometric", "--data", data, "--oracle", "perfect"]);
    assert!(!o.status.success() && text(&o).contains("unknown --oracle 'perfect'"));
}

#[test]
fn the_improved_extractor_trains_and_answers() {
    // Height plane, kind head, vision target and longer PV-DM inference: the model
    // directory loads and `predict` answers through the frozen E with three planes.
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("m");
    let o = train_with(
        &out,
        &[
            "--height-plane",
            "--kind-head",
            "--space-head",
            "--extractor-target",
            "vision",
            "--pvdm-infer-epochs",
            "30",
            "--language-heads",
            "--map-features",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let m = manifest(&out);
    // The heads are listed with their checksum and their test accuracies.
    assert!(out.join("language_heads.safetensors").exists());
    assert!(m["files"]["language_heads.safetensors"]["sha256"].is_string());
    assert_eq!(
        m["language_heads"]["test_accuracy"]
            .as_array()
            .expect("accuracies")
            .len(),
        5
    );
    assert_eq!(m["extractor"]["config"]["height_plane"], true);
    assert_eq!(m["extractor"]["config"]["kind_head"], true);
    assert_eq!(m["extractor"]["config"]["space_head"], true);
    assert_eq!(m["extractor"]["training"]["target"], "vision");
    assert_eq!(m["pvdm"]["config"]["infer_epochs"], 30);
    assert_eq!(m["map_features"], true);
    // The model reads the area's map entry: without one (and a depth image that is no
    // observation of the areas file) predict says what to give.
    let o = predict(&out, &a_depth_image(), &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--area-size"), "{}", text(&o));
    let map = [
        "--furniture",
        "table",
        "--area-size",
        "0.45,0.5",
        "--reach",
        "0.2",
    ];
    let o = predict(&out, &a_depth_image(), &map);
    assert!(o.status.success(), "{}", text(&o));
    let bad = [
        "--furniture",
        "table",
        "--area-size",
        "0.45,-0.5",
        "--reach",
        "0.2",
    ];
    let o = predict(&out, &a_depth_image(), &bad);
    assert!(!o.status.success());
    assert!(text(&o).contains("size -0.5"), "{}", text(&o));
    // Or from the areas file, by the area's id.
    let o = predict(&out, &a_depth_image(), &["--area", "shelf-1/level-2"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value =
        serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).expect("json");
    assert_eq!(v["map"]["furniture"], "shelf");
    assert!(
        v["map"]["from"]
            .as_str()
            .expect("from")
            .contains("shelf-1/level-2")
    );
    let o = predict(&out, &a_depth_image(), &map);
    let v: serde_json::Value =
        serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).expect("json");
    let p: f64 = ["A1", "A2", "A3", "A4"]
        .iter()
        .map(|k| v["probabilities"][k].as_f64().expect("number"))
        .sum();
    assert!((p - 1.0).abs() < 1e-4, "{v}");
    // A damaged heads file is refused by name, before any answer.
    let heads = out.join("language_heads.safetensors");
    let mut bytes = std::fs::read(&heads).expect("read");
    let last = bytes.len() - 1;
    bytes[last] ^= 0x55;
    std::fs::write(&heads, bytes).expect("write");
    let o = predict(&out, &a_depth_image(), &map);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("language_heads.safetensors"),
        "{}",
        text(&o)
    );
}

#[test]
fn the_predictor_reproduces_the_test_confusion_of_a_model_with_rule_features() {
    // The rule features are assembled twice: by the training pipeline over the data
    // set and by the predictor per area and instruction. If the two differed (order,
    // context, sizes), the frozen D would answer the test split otherwise than it
    // scored in training: the predictor's classes must give the manifest's test
    // confusion, and its calibrated probabilities the manifest's validation NLL.
    use mmcgan::dataset::format::{Dataset, Split};
    use mmcgan::model::predictor::Predictor;
    use mmcgan::train::pipeline::{self, Splitting};

    let tmp = tempfile::tempdir().expect("tmp");
    let data = tmp.path().join("ds");
    let o = run(&[
        "dataset",
        "synth",
        "--out",
        data.to_str().expect("utf-8"),
        "--seed",
        "5",
        "--samples",
        "160",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("m");
    let o = run(&[
        "train",
        "--data",
        data.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--corpus-sentences",
        "3000",
        "--extractor-epochs",
        "1",
        "--epochs",
        "15",
        "--trials",
        "1",
        "--heads-only",
        "--map-features",
        "--rule-features",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let m = manifest(&out);
    assert_eq!(m["rule_features"], true, "{m}");
    // --paper-inputs keeps the reused PV-DM and E alone: none of the blocks after
    // them, and it cannot be asked for with one.
    let paper = tmp.path().join("paper");
    let reuse_paper = |extra: &[&str]| {
        let mut args = vec![
            "train",
            "--data",
            data.to_str().expect("utf-8"),
            "--out",
            paper.to_str().expect("utf-8"),
            "--reuse",
            out.to_str().expect("utf-8"),
            "--paper-inputs",
            "--method",
            "baseline",
            "--epochs",
            "2",
            "--trials",
            "1",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let o = reuse_paper(&[]);
    assert!(o.status.success(), "{}", text(&o));
    let pm = manifest(&paper);
    // (false is left out of the manifest)
    assert_ne!(pm["map_features"], true, "{pm}");
    assert_ne!(pm["rule_features"], true, "{pm}");
    assert!(pm["language_heads"].is_null(), "{pm}");
    assert_eq!(
        pm["files"]["extractor.safetensors"],
        m["files"]["extractor.safetensors"]
    );
    let o = reuse_paper(&["--map-features", "--force"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--paper-inputs"), "{}", text(&o));
    // The calibrated top class: D's own where calibration is temperature alone.
    let want: Vec<Vec<u64>> = m["calibration"]["test_confusion_after"]
        .as_array()
        .expect("confusion")
        .iter()
        .map(|row| {
            row.as_array()
                .expect("row")
                .iter()
                .map(|v| v.as_u64().expect("count"))
                .collect()
        })
        .collect();

    let unbiased = m["calibration"]["bias"]
        .as_array()
        .expect("bias")
        .iter()
        .all(|b| b.as_f64() == Some(0.0));
    if unbiased {
        assert_eq!(
            m["calibration"]["test_confusion_after"], m["discriminator"]["test_confusion"],
            "temperature alone moved the top class"
        );
    }

    let p = Predictor::load(&out).expect("load");
    let ds = Dataset::open(&data).expect("open");
    // A predictor's calibrated p(A1)..p(A4) of one sample, as the node computes them.
    let probs_of = |p: &Predictor, i: usize| {
        let r = &ds.samples[i];
        let frame = ds.load_depth(r).expect("depth").to_metres();
        let map = pipeline::area_map(&ds, r).expect("map");
        let area = p
            .area_feature(&frame, pipeline::meta_of(r), Some(&map))
            .expect("area");
        p.score(&r.instruction, &r.context, &[&area])
            .expect("score")
            .probs[0]
    };
    let probs = |i: usize| probs_of(&p, i);
    let mut got = vec![vec![0u64; 4]; 4];
    for i in pipeline::indices(&ds, Splitting::Standard, Split::Test) {
        let pr = probs(i);
        // The first of equal maxima, as the node and the manifest take it.
        let q = (0..4).fold(0, |b, k| if pr[k] > pr[b] { k } else { b });
        got[ds.samples[i].label.index()][q] += 1;
    }
    assert!(
        got.iter().flatten().sum::<u64>() >= 10,
        "too few test samples"
    );
    assert_eq!(
        got, want,
        "the predictor's test confusion against the manifest's"
    );

    let valid = pipeline::indices(&ds, Splitting::Standard, Split::Valid);
    let mut nll = 0.0f64;
    for &i in &valid {
        nll -= f64::from(probs(i)[ds.samples[i].label.index()]).ln();
    }
    nll /= valid.len() as f64;
    let want = m["calibration"]["valid_nll_after"]
        .as_f64()
        .expect("valid NLL");
    assert!(
        (nll - want).abs() < 1e-4 * want.max(1.0),
        "the predictor's validation NLL {nll} against the manifest's {want} (differ by {})",
        nll - want
    );

    // A class bias in the manifest reaches the answer: with the same T, p(k) moves by
    // exp(b_k), renormalised.
    let biased = tmp.path().join("biased");
    std::fs::create_dir_all(&biased).expect("mkdir");
    for e in std::fs::read_dir(&out).expect("ls") {
        let e = e.expect("entry");
        if e.path().is_file() {
            std::fs::copy(e.path(), biased.join(e.file_name())).expect("copy");
        }
    }
    let b = [1.0f64, 0.5, -0.5, -1.0];
    let mut mb = m.clone();
    mb["calibration"]["bias"] = serde_json::json!(b);
    mb["format_version"] = serde_json::json!(2);
    std::fs::write(biased.join("manifest.json"), mb.to_string()).expect("write");
    let pb = Predictor::load(&biased).expect("load the biased copy");
    for &i in valid.iter().take(5) {
        let got = probs_of(&pb, i);
        let p0 = probs(i);
        let w: Vec<f64> = (0..4).map(|k| f64::from(p0[k]) * b[k].exp()).collect();
        let sum: f64 = w.iter().sum();
        for k in 0..4 {
            assert!(
                (f64::from(got[k]) - w[k] / sum).abs() < 1e-4,
                "class {k}: {got:?} against {p0:?} moved by the bias"
            );
        }
    }
}

#[test]
fn eval_uses_the_models_heads_on_another_data_set_and_refits_them_on_their_own() {
    // Heads fitted on another data set's training split have read no sentence of this
    // one, so eval uses them as it uses the models' PV-DM and E; on the data set they
    // were fitted on, its splittings' test sentences are in them, so they are refitted.
    let tmp = tempfile::tempdir().expect("tmp");
    let models = tmp.path().join("m");
    let o = train_with(&models, &["--heads-only", "--method", "baseline"]);
    assert!(o.status.success(), "{}", text(&o));
    let heads_sha = manifest(&models)["files"]["language_heads.safetensors"]["sha256"].clone();
    assert!(heads_sha.is_string(), "{}", manifest(&models));
    let synth = |out: &Path, seed: u64, samples: usize| {
        let (seed, samples) = (seed.to_string(), samples.to_string());
        let o = run(&[
            "dataset",
            "synth",
            "--out",
            out.to_str().expect("utf-8"),
            "--seed",
            &seed,
            "--samples",
            &samples,
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", text(&o));
    };
    let other = tmp.path().join("other");
    synth(&other, 4, crate::common::SMALL);
    // One trial of the cell `only` in `parts`.
    let eval_on = |data: &Path, out: &Path, (parts, only): (&str, &str), extra: &[&str]| {
        let extra = [&["--only", only, "--extractor-epochs", "1"][..], extra].concat();
        eval_of(&models, data, out, "1", parts, &extra)
    };
    let one_cell = ("structures", "baseline:I+C+V:1");
    let header = |out: &Path| -> serde_json::Value {
        let lines = std::fs::read_to_string(out.join("trials.jsonl")).expect("jsonl");
        let first = lines.lines().next().expect("a header line");
        serde_json::from_str::<serde_json::Value>(first).expect("header")["header"].clone()
    };

    // Both parts: the standard split and the unseen areas (whose E is retrained).
    let out = tmp.path().join("on-other");
    let both = ("structures,unseen", "baseline:I+C+V:4");
    let o = eval_on(&other, &out, both, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        text(&o)
            .matches("language heads (test, the models' own)")
            .count(),
        2,
        "{}",
        text(&o)
    );
    assert_eq!(header(&out)["heads"], heads_sha);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("json"))
            .expect("report.json");
    assert_eq!(report["heads"], heads_sha);
    // A journal of the models' heads is not resumed with refitted ones.
    let o = eval_on(&other, &out, both, &["--resume", "--refit-heads"]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("written for other models"),
        "{}",
        text(&o)
    );

    let refit = tmp.path().join("refit");
    let o = eval_on(&other, &refit, one_cell, &["--refit-heads"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("language heads (test):"), "{}", text(&o));
    assert!(header(&refit).get("heads").is_none(), "{}", header(&refit));

    let own = tmp.path().join("on-own");
    let o = eval_on(small_dataset(), &own, one_cell, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("language heads (test):"), "{}", text(&o));
    assert!(header(&own).get("heads").is_none(), "{}", header(&own));

    // Another data set of the models' seed shares their sentences slot by slot.
    let same_seed = tmp.path().join("same-seed");
    synth(&same_seed, 3, crate::common::SMALL + 6);
    let out = tmp.path().join("on-same-seed");
    let o = eval_on(&same_seed, &out, one_cell, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("language heads (test):"), "{}", text(&o));
    assert!(header(&out).get("heads").is_none(), "{}", header(&out));
}
