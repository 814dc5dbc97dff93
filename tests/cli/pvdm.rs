//! `mmcgan pvdm`: training to a file and inference in separate processes.

use crate::common::{run, text};

#[test]
fn inference_is_the_same_in_every_process_and_reports_odd_input() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let corpus = tmp.path().join("c.txt");
    let model = tmp.path().join("pvdm.safetensors");
    let p = |x: &std::path::Path| x.to_str().expect("utf-8").to_string();
    let o = run(&[
        "dataset",
        "corpus",
        "--out",
        &p(&corpus),
        "--sentences",
        "3000",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&[
        "pvdm",
        "train",
        "--corpus",
        &p(&corpus),
        "--out",
        &p(&model),
        "--dim",
        "16",
        "--min-count",
        "2",
    ]);
    assert!(o.status.success(), "{}", text(&o));

    let infer = |s: &str| {
        let o = run(&["pvdm", "infer", "--model", &p(&model), s]);
        assert!(o.status.success(), "{}", text(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        v
    };
    let a = infer("Put the milk on the shelf, please.");
    let b = infer("Put the milk on the shelf, please.");
    assert_eq!(a, b, "two processes, one vector");
    assert_eq!(a["vector"].as_array().map(|v| v.len()), Some(16));
    assert_eq!(a["empty"], false);
    let u = infer("put the xylophone on the shelf");
    assert_eq!(u["unknown"], serde_json::json!(["xylophone"]));
    let e = infer("");
    assert_eq!(e["empty"], true);

    // A damaged model file is refused with its name.
    std::fs::write(&model, b"not a model").expect("write");
    let o = run(&["pvdm", "infer", "--model", &p(&model), "hello"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("pvdm.safetensors"), "{}", text(&o));
}
