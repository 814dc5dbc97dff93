//! An independent DDS implementation (Eclipse Cyclone DDS, Python binding from PyPI)
//! sends an instruction to `mmcgan node` and decodes the answer with types generated
//! from msg/; the probabilities must equal the node logic's own. Runs in a private
//! network namespace made by the test. The binding is installed into target/pydeps
//! when missing (`.ci/run` installs it); `cargo test -- --skip interop` leaves it out.

use crate::common::{INNER, python_deps, root};

use std::process::{Command, Stdio};
use std::time::Instant;

use mmcgan::model::predictor::Predictor;
use mmcgan::node::core::Settings;

const TEXT: &str = "Put the cup on the table, please.";

#[test]
fn cyclone_dds_peer_gets_the_ranked_answer() {
    if std::env::var_os(INNER).is_none() {
        let pydeps = python_deps("cyclonedds.domain", "cyclonedds==11.0.1");
        return crate::common::in_netns(
            "cyclone_dds_peer_gets_the_ranked_answer",
            "23",
            &[("PYTHONPATH", pydeps.as_os_str())],
        );
    }
    let mut node = Command::new(env!("CARGO_BIN_EXE_mmcgan"))
        .args(["node", "--ros-args", "--log-level", "warn"])
        .current_dir(root())
        .env("ROS_DOMAIN_ID", "23")
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let out = Command::new("timeout")
        .args(["60", "python3"])
        .arg(root().join("tests/interop/cyclone_instruct.py"))
        .args([TEXT, "23"])
        .output()
        .unwrap();
    let _ = Command::new("kill")
        .args(["-INT", &node.id().to_string()])
        .status();
    let _ = node.wait();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();

    // The same instruction through the node logic in this process.
    let areas = root().join("config/areas.toml");
    let mut core = mmcgan::config::core_from_files(
        Predictor::load(&root().join("models")).unwrap(),
        &areas,
        Settings::default(),
    )
    .unwrap();
    let want = core.on_instruction(Ok(TEXT.into()), 0.0, Instant::now());
    assert_eq!(got["status"], 0);
    assert_eq!(got["sequence"], 1);
    same_ranking(&got, &want);
    // The rank_areas service, called as a ROS 2 client calls it (rq/.../rr/ topics),
    // with a context of the request's own.
    let svc = &got["service"];
    let ctx = "The robot is holding the cup.";
    let want = core.on_request(Ok(TEXT.into()), Some(ctx.into()), 0.0, Instant::now());
    assert_eq!(svc["status"], 0, "{svc}");
    assert_eq!(svc["sequence"], 2);
    assert_eq!(svc["instruction"], TEXT);
    assert_eq!(svc["context"], ctx);
    same_ranking(svc, &want);
}

fn same_ranking(
    got: &serde_json::Value,
    want: &mmcgan::interfaces::msgs::TargetAreaLikelihoodArray,
) {
    let areas = got["areas"].as_array().unwrap();
    assert_eq!(areas.len(), want.areas.len());
    for (g, w) in areas.iter().zip(&want.areas) {
        assert_eq!(g["id"], w.area_id.as_str());
        assert_eq!(g["rank"], w.rank);
        assert_eq!(g["class"], w.predicted_class);
        for (gp, wp) in g["p"].as_array().unwrap().iter().zip(w.probabilities) {
            assert!(
                (gp.as_f64().unwrap() - f64::from(wp)).abs() < 1e-6,
                "{g} vs {w:?}"
            );
        }
    }
}
