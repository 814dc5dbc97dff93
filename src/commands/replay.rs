//! `mmcgan replay`: the node's logic over a bag, offline. Messages are fed to the
//! same [`Core`] the node runs, in the order of their receive time, with the node's
//! clock set to that time, so a replay is deterministic (up to the latency field).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context as _, bail};

use mmcgan::bag::synth::{Accuracy, expected_of};
use mmcgan::bag::{BagReader, BagWriter, cdr};
use mmcgan::model::predictor::Predictor;
use mmcgan::node::config::AreasFile;
use mmcgan::node::core::{Core, Level, Settings};
use mmcgan::ros::msgs::{Float64, Image, JointState, TargetAreaLikelihoodArray};

use super::node::DEPTH_TOPIC;
use crate::cli::ReplayArgs;

/// Input topics (the node's defaults) and the type each must have.
const INPUTS: [(&str, &str); 6] = [
    (DEPTH_TOPIC, "sensor_msgs/msg/Image"),
    ("/joint_states", "sensor_msgs/msg/JointState"),
    ("/camera_height", "std_msgs/msg/Float64"),
    ("/instruction", "std_msgs/msg/String"),
    ("/context", "std_msgs/msg/String"),
    ("/target_area_node/capture", "std_msgs/msg/String"),
];

pub fn run(a: ReplayArgs) -> anyhow::Result<()> {
    let out = a.out.clone().unwrap_or_else(|| {
        let name = a
            .bag
            .file_name()
            .map_or("bag".into(), |n| n.to_string_lossy().into_owned());
        PathBuf::from(format!("replay-{name}"))
    });
    if out.exists() {
        bail!("--out {} already exists", out.display());
    }
    let remaps = mmcgan::bag::parse_remaps(&a.remap).map_err(anyhow::Error::msg)?;
    let reader = BagReader::open(&a.bag)?;
    for from in remaps.keys() {
        if !reader.info.topics.iter().any(|t| &t.name == from) {
            bail!("--remap: {from} is not a topic of {}", a.bag.display());
        }
    }
    let mut inputs = vec![None; reader.info.topics.len()];
    for (i, t) in reader.info.topics.iter().enumerate() {
        let name_in = remaps.get(&t.name).unwrap_or(&t.name);
        if let Some((name, ty)) = INPUTS.iter().find(|(n, _)| n == name_in) {
            if *ty != t.type_name {
                bail!(
                    "{}: topic {} is {}, the node reads {ty} on {name}",
                    a.bag.display(),
                    t.name,
                    t.type_name
                );
            }
            inputs[i] = Some(*name);
        }
    }
    let expected = expected_of(&reader.info)
        .map_err(|e| anyhow::anyhow!("{}: metadata.yaml: {e}", a.bag.display()))?;
    let areas_path = a.areas.clone().unwrap_or_else(|| {
        let own = a.bag.join("areas.toml");
        if own.is_file() {
            own
        } else {
            PathBuf::from("config/areas.toml")
        }
    });
    let predictor = Predictor::load(&a.models)
        .with_context(|| format!("loading the models in {}", a.models.display()))?;
    let areas = AreasFile::load(&areas_path)?;
    println!(
        "areas from {} ({} area(s))",
        areas_path.display(),
        areas.areas.len()
    );
    let mut core = Core::new(predictor, areas_path.clone(), areas, Settings::default())
        .map_err(anyhow::Error::msg)?;
    let started = Instant::now();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut bag = BagWriter::create(&out.join("answers"))?;
    let topic = bag.add_topic(
        "/target_area_likelihood",
        "mmcgan_msgs/msg/TargetAreaLikelihoodArray",
        &mmcgan::bag::qos::offered_yaml(&mmcgan::ros::dds::COMMANDS),
    )?;
    let mut json = String::new();
    let mut answers: Vec<TargetAreaLikelihoodArray> = Vec::new();
    let mut counts = [0usize; 3];
    let mut skipped: Vec<u64> = vec![0; reader.info.topics.len()];
    let summary = reader.for_each(a.on_damage.into(), |m| -> anyhow::Result<()> {
        let now = m.log_time_ns as f64 * 1e-9;
        match inputs[m.topic] {
            Some(n) if n == DEPTH_TOPIC => match cdr::decode::<Image>(&m.data) {
                Ok(img) => core.on_depth(&img, now),
                Err(e) => core.on_undecodable(n, &e, now),
            },
            Some("/joint_states") => match cdr::decode::<JointState>(&m.data) {
                Ok(js) => core.on_joint_states(&js, now),
                Err(e) => core.on_undecodable("/joint_states", &e, now),
            },
            Some("/camera_height") => match cdr::decode::<Float64>(&m.data) {
                Ok(h) => core.on_camera_height(h.data, now),
                Err(e) => core.on_undecodable("/camera_height", &e, now),
            },
            Some("/context") => core.on_context(cdr::decode::<String>(&m.data), now),
            Some("/target_area_node/capture") => {
                let _ = core.on_capture(cdr::decode::<String>(&m.data), now);
            }
            Some("/instruction") => {
                let ans = core.on_instruction(cdr::decode::<String>(&m.data), now, Instant::now());
                counts[usize::from(ans.status.min(2))] += 1;
                bag.write(
                    topic,
                    m.log_time_ns,
                    &cdr::encode(&ans).map_err(anyhow::Error::msg)?,
                )?;
                json += &serde_json::to_string(&ans)?;
                json.push('\n');
                if expected.is_some() {
                    answers.push(ans);
                }
            }
            _ => skipped[m.topic] += 1,
        }
        for (level, msg) in core.drain_logs() {
            if level >= Level::Warn {
                eprintln!("[{level:?}] [{now:.6}] {msg}");
            }
        }
        Ok(())
    })?;
    bag.finish()?;
    std::fs::write(out.join("answers.jsonl"), json)
        .with_context(|| format!("writing {}", out.display()))?;
    let wall = started.elapsed().as_secs_f64();
    let span = reader.info.duration_ns as f64 * 1e-9;
    let speed = if wall > 0.0 {
        span / wall
    } else {
        f64::INFINITY
    };
    let others: Vec<String> = reader
        .info
        .topics
        .iter()
        .zip(&skipped)
        .filter(|(_, n)| **n > 0)
        .map(|(t, n)| format!("{} ({}, {n})", t.name, t.type_name))
        .collect();
    println!(
        "replayed {} messages of {:.2} s of bag in {wall:.2} s ({speed:.1}x real time): {} instruction(s) answered, {} ok, {} partial, {} error; answers in {}",
        summary.read(),
        span,
        counts.iter().sum::<usize>(),
        counts[0],
        counts[1],
        counts[2],
        out.display()
    );
    if !others.is_empty() {
        println!("not read by the node: {}", others.join(", "));
    }
    for d in &summary.damage {
        println!("damage: {d}");
    }
    let accuracy = expected.as_ref().map(|e| Accuracy::of(&answers, e));
    if let Some(acc) = &accuracy {
        println!("{}", acc.line());
    }
    let report = serde_json::json!({
        "bag": a.bag,
        "areas_file": areas_path,
        "messages_read": summary.read(),
        "messages_in_metadata": reader.info.message_count,
        "damage": summary.damage,
        "answers": { "ok": counts[0], "partial": counts[1], "error": counts[2] },
        "bag_seconds": span,
        "wall_seconds": wall,
        "accuracy": accuracy,
    });
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )
    .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}
