//! The data set generator end to end: determinism, the format round trip, the label
//! rule against the recorded facts, `stats`, and bad input.

use std::path::Path;

use crate::common::{SMALL, copy_dataset, run, small_dataset, text, walk};
use mmcgan::dataset::format::{Dataset, SAMPLES};
use mmcgan::domain::furniture::find_furniture;
use mmcgan::domain::language::{InstructionType, LanguageSpec};
use mmcgan::domain::objects::CARRIED;
use mmcgan::domain::rule::{Facts, Reason, rule};

fn synth(out: &Path, seed: &str, extra: &[&str], threads: Option<&str>) -> std::process::Output {
    let mut cmd = crate::common::bin();
    cmd.args([
        "dataset",
        "synth",
        "--out",
        out.to_str().expect("utf-8"),
        "--seed",
        seed,
    ])
    .args(["--samples", &SMALL.to_string(), "--quiet"])
    .args(extra);
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t);
    }
    cmd.output().expect("run")
}

#[test]
fn same_seed_gives_the_same_bytes_on_any_thread_count() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    let c = tmp.path().join("c");
    assert!(synth(&a, "3", &[], Some("1")).status.success());
    assert!(synth(&b, "3", &[], Some("2")).status.success());
    assert!(synth(&c, "4", &[], None).status.success());
    let (fa, fb) = (walk(&a), walk(&b));
    assert_eq!(
        fa.len(),
        SMALL + 2,
        "manifest, samples and one PNG per sample"
    );
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x.strip_prefix(&a).ok(), y.strip_prefix(&b).ok());
        assert!(
            std::fs::read(x).ok() == std::fs::read(y).ok(),
            "{} differs",
            x.display()
        );
    }
    // And the shared small data set (seed 3, default threads) is the same again.
    let shared = small_dataset();
    assert_eq!(
        std::fs::read(a.join(SAMPLES)).ok(),
        std::fs::read(shared.join(SAMPLES)).ok()
    );
    assert_ne!(
        std::fs::read(a.join(SAMPLES)).ok(),
        std::fs::read(c.join(SAMPLES)).ok(),
        "another seed gives another data set"
    );
}

#[test]
fn format_round_trips() {
    let dir = small_dataset();
    let ds = Dataset::open(dir).expect("open");
    ds.check_images().expect("images");
    assert_eq!(ds.samples.len(), SMALL);
    // Records re-serialise to exactly the lines on disk.
    let raw = std::fs::read_to_string(dir.join(SAMPLES)).expect("read");
    for (line, rec) in raw.lines().zip(&ds.samples) {
        assert_eq!(serde_json::to_string(rec).expect("json"), line);
    }
    let sha = mmcgan::digest::sha256_hex(raw.as_bytes());
    assert_eq!(sha, ds.manifest.samples_sha256);
    let counted = mmcgan::dataset::format::count_by_split(&ds.samples, false);
    assert_eq!(counted, ds.manifest.counts);
    for rec in &ds.samples {
        let img = ds.load_depth(rec).expect("depth");
        assert_eq!((img.width, img.height), (640, 480));
        let valid = img.data.iter().filter(|d| **d > 0).count();
        assert!(
            valid > 640 * 480 / 2,
            "{}: only {valid} valid pixels",
            rec.id
        );
        assert!(
            img.data.iter().all(|d| *d == 0 || (450..=6000).contains(d)),
            "{}",
            rec.id
        );
        assert!(["train", "valid", "test"].contains(&rec.split.name()));
    }
}

#[test]
fn labels_follow_the_rule_from_the_recorded_facts() {
    let ds = Dataset::open(small_dataset()).expect("open");
    for rec in &ds.samples {
        let f = &rec.facts;
        let object = CARRIED
            .iter()
            .position(|c| c.key == f.object)
            .expect("known object");
        let facts = Facts {
            furniture: rec.furniture,
            target_height_m: rec.target_height_m,
            reach_depth_m: f.reach_depth_m,
            free_square_m: f.free_square_m,
            object_size_m: f.object_size_m,
            clearance_m: f.clearance_m.unwrap_or(f64::INFINITY),
            visible_fraction: f.area_visible_fraction,
            language: LanguageSpec {
                object,
                instruction: f.instruction_type,
                instruction_furniture: f.instruction_furniture,
                context: f.context_type,
                context_furniture: f.context_furniture,
            },
        };
        assert_eq!(rule(&facts).class, rec.label_clean, "{}", rec.id);
        assert_eq!(rec.rule_facts(), facts, "{}", rec.id);
        // Without the sentences' furniture the class can only get better; it is
        // worse exactly when every factor that set it is a language factor.
        let vision = rec.vision_class();
        assert!(vision <= rec.label_clean, "{}", rec.id);
        let by_language = !f.reasons.is_empty()
            && f.reasons.iter().all(|r| {
                matches!(
                    r,
                    Reason::FurnitureMismatch | Reason::TableDeskMismatch | Reason::Source
                )
            });
        assert_eq!(vision < rec.label_clean, by_language, "{}", rec.id);
        // The sentences say what the facts say.
        assert_eq!(
            find_furniture(&rec.instruction),
            f.instruction_furniture,
            "{}",
            rec.instruction
        );
        assert_eq!(
            find_furniture(&rec.context),
            f.context_furniture,
            "{}",
            rec.context
        );
        assert_eq!(
            f.instruction_type == InstructionType::Named,
            f.instruction_furniture.is_some()
        );
        if rec.label != rec.label_clean {
            assert_ne!(format!("{:?}", rec.label_noise), "None", "{}", rec.id);
        }
    }
}

#[test]
fn stats_prints_the_tables_and_writes_a_contact_sheet() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sheet = tmp.path().join("sheet.png");
    let o = run(&[
        "dataset",
        "stats",
        small_dataset().to_str().expect("utf-8"),
        "--sheet",
        sheet.to_str().expect("utf-8"),
    ]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(
        out.contains("Data collection statistics (tab:data_coll)"),
        "{out}"
    );
    assert!(
        out.contains("Statistics of the data set (tab:data_table)"),
        "{out}"
    );
    assert!(out.contains("unseen-areas"), "{out}");
    assert!(out.contains("pairing independent"), "{out}");
    assert!(out.contains("Decided by the language"), "{out}");
    let sum_line = out
        .lines()
        .find(|l| l.starts_with("Sum ") && l.trim_end().ends_with(&SMALL.to_string()));
    assert!(sum_line.is_some(), "{out}");
    let img = image::open(&sheet).expect("sheet is an image");
    assert!(img.width() >= 1300 && img.height() >= 300);
}

fn damaged(setup: impl FnOnce(&Path)) -> String {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("ds");
    copy_dataset(small_dataset(), &dir);
    setup(&dir);
    let o = run(&["dataset", "stats", dir.to_str().expect("utf-8")]);
    assert!(!o.status.success(), "stats must fail on a damaged data set");
    text(&o)
}

#[test]
fn stats_names_the_damage() {
    let out = damaged(|d| std::fs::remove_file(d.join("depth/s000005.png")).expect("rm"));
    assert!(
        out.contains("sample s000005") && out.contains("missing"),
        "{out}"
    );

    let out = damaged(|d| {
        let p = d.join(SAMPLES);
        let mut s = std::fs::read_to_string(&p).expect("read");
        s = s.replacen("{\"id\":\"s000002\"", "{\"id\":\"s000002\",oops", 1);
        std::fs::write(&p, s).expect("write");
    });
    assert!(out.contains("line 3"), "{out}");

    let out = damaged(|d| {
        let img = mmcgan::depth::DepthImage::new(320, 240, vec![1000; 320 * 240]).expect("img");
        img.write_png(&d.join("depth/s000007.png")).expect("write");
    });
    assert!(
        out.contains("sample s000007") && out.contains("320x240"),
        "{out}"
    );

    let out = damaged(|d| {
        image::RgbImage::new(640, 480)
            .save(d.join("depth/s000001.png"))
            .expect("save");
    });
    assert!(
        out.contains("sample s000001") && out.contains("16-bit"),
        "{out}"
    );

    let out = damaged(|d| {
        let p = d.join(SAMPLES);
        let s = std::fs::read_to_string(&p).expect("read");
        let cut: Vec<&str> = s.lines().take(SMALL - 1).collect();
        std::fs::write(&p, cut.join("\n")).expect("write");
    });
    assert!(out.contains("manifest says 24 samples"), "{out}");

    let out = damaged(|d| std::fs::write(d.join("manifest.json"), "{").expect("write"));
    assert!(out.contains("manifest.json"), "{out}");
}

#[test]
fn bad_arguments_fail_clearly_and_leave_nothing_behind() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let o = synth(&out, "1", &["--preset", "huge"], None);
    assert!(!o.status.success());
    assert!(text(&o).contains("unknown preset 'huge'"), "{}", text(&o));

    let o = crate::common::run(&[
        "dataset",
        "synth",
        "--out",
        out.to_str().expect("utf-8"),
        "--samples",
        "0",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("at least"), "{}", text(&o));
    assert!(!out.exists(), "no directory is created for a refused run");

    // An existing non-empty directory needs --force.
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("keep.txt"), "mine").expect("write");
    let o = synth(&out, "1", &[], None);
    assert!(!o.status.success());
    assert!(text(&o).contains("--force"), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt"))
            .ok()
            .as_deref(),
        Some("mine")
    );
    let o = synth(&out, "1", &["--force"], None);
    assert!(o.status.success(), "{}", text(&o));
    assert!(!out.join("keep.txt").exists() && out.join("manifest.json").exists());

    // An output below a regular file cannot be created.
    let file = tmp.path().join("file");
    std::fs::write(&file, "x").expect("write");
    let o = synth(&file.join("ds"), "1", &[], None);
    assert!(!o.status.success());
    assert!(text(&o).contains("file"), "{}", text(&o));

    // `--out .` in an empty directory writes the data set there.
    let here = tmp.path().join("here");
    std::fs::create_dir_all(&here).expect("mkdir");
    let o = crate::common::bin()
        .current_dir(&here)
        .args([
            "dataset",
            "synth",
            "--out",
            ".",
            "--samples",
            "12",
            "--quiet",
        ])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", text(&o));
    assert!(here.join("manifest.json").is_file());

    // No temporary directories are left next to the outputs.
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .expect("read_dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn large_preset_uses_more_furniture_with_the_same_generator() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("large");
    let o = synth(&out, "2", &["--preset", "large"], None);
    assert!(o.status.success(), "{}", text(&o));
    let ds = Dataset::open(&out).expect("open");
    assert_eq!(ds.manifest.preset, "large");
    assert!(
        ds.manifest.areas.len() > 41,
        "{} areas",
        ds.manifest.areas.len()
    );
    let paper = mmcgan::dataset::generate::Preset::Large.default_samples();
    assert!(paper >= 20_000);
}

#[test]
fn corpus_writes_the_requested_sentences() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = tmp.path().join("corpus.txt");
    let o = run(&[
        "dataset",
        "corpus",
        "--out",
        path.to_str().expect("utf-8"),
        "--sentences",
        "20000",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let text = std::fs::read_to_string(&path).expect("read");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 20_000);
    let distinct: std::collections::HashSet<&&str> = lines.iter().collect();
    assert!(
        distinct.len() > 8_000,
        "{} distinct sentences",
        distinct.len()
    );
}
