//! `mmcgan replay`: the node's logic over a bag, offline. Messages are fed to the
//! same [`Core`] the node runs, in the order of their receive time, with the node's
//! clock set to that time, so a replay is deterministic (up to the latency field).

use std::time::Instant;

use anyhow::{Context as _, bail};

use mmcgan::bag::{BagReader, BagWriter, cdr};
use mmcgan::model::predictor::Predictor;
use mmcgan::node::config::AreasFile;
use mmcgan::node::core::{Core, Settings};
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
    if a.out.exists() {
        bail!("--out {} already exists", a.out.display());
    }
    let reader = BagReader::open(&a.bag)?;
    for t in &reader.info.topics {
        if let Some((_, ty)) = INPUTS.iter().find(|(n, _)| *n == t.name)
            && *ty != t.type_name
        {
            bail!(
                "{}: topic {} is {}, the node reads {ty}",
                a.bag.display(),
                t.name,
                t.type_name
            );
        }
    }
    let predictor = Predictor::load(&a.models)
        .with_context(|| format!("loading the models in {}", a.models.display()))?;
    let areas = AreasFile::load(&a.areas)?;
    let mut core = Core::new(predictor, a.areas.clone(), areas, Settings::default())
        .map_err(anyhow::Error::msg)?;
    let started = Instant::now();
    let messages = reader.messages()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut bag = BagWriter::create(&a.out.join("answers"))?;
    let topic = bag.add_topic(
        "/target_area_likelihood",
        "mmcgan_msgs/msg/TargetAreaLikelihoodArray",
        "[]",
    )?;
    let mut json = String::new();
    let mut counts = [0usize; 3];
    let mut skipped = 0usize;
    for m in &messages {
        let t = &reader.info.topics[m.topic];
        let now = m.log_time_ns as f64 * 1e-9;
        match t.name.as_str() {
            n if n == DEPTH_TOPIC => match cdr::decode::<Image>(&m.data) {
                Ok(img) => core.on_depth(&img, now),
                Err(e) => core.on_undecodable(n, &e, now),
            },
            "/joint_states" => match cdr::decode::<JointState>(&m.data) {
                Ok(js) => core.on_joint_states(&js, now),
                Err(e) => core.on_undecodable("/joint_states", &e, now),
            },
            "/camera_height" => match cdr::decode::<Float64>(&m.data) {
                Ok(h) => core.on_camera_height(h.data, now),
                Err(e) => core.on_undecodable("/camera_height", &e, now),
            },
            "/context" => core.on_context(cdr::decode::<String>(&m.data), now),
            "/target_area_node/capture" => {
                let _ = core.on_capture(cdr::decode::<String>(&m.data), now);
            }
            "/instruction" => {
                let ans: TargetAreaLikelihoodArray =
                    core.on_instruction(cdr::decode::<String>(&m.data), now, Instant::now());
                counts[usize::from(ans.status.min(2))] += 1;
                bag.write(
                    topic,
                    m.log_time_ns,
                    &cdr::encode(&ans).map_err(anyhow::Error::msg)?,
                )?;
                json += &serde_json::to_string(&ans)?;
                json.push('\n');
            }
            _ => skipped += 1,
        }
        for (level, msg) in core.drain_logs() {
            if level >= mmcgan::node::core::Level::Warn {
                eprintln!("[{level:?}] [{now:.6}] {msg}");
            }
        }
    }
    bag.finish()?;
    std::fs::write(a.out.join("answers.jsonl"), json)
        .with_context(|| format!("writing {}", a.out.display()))?;
    let wall = started.elapsed().as_secs_f64();
    let span = reader.info.duration_ns as f64 * 1e-9;
    println!(
        "replayed {} messages ({skipped} on other topics) of {:.2} s of bag in {wall:.2} s ({:.1}x real time): {} instruction(s) answered, {} ok, {} partial, {} error; answers in {}",
        messages.len(),
        span,
        if wall > 0.0 {
            span / wall
        } else {
            f64::INFINITY
        },
        counts.iter().sum::<usize>(),
        counts[0],
        counts[1],
        counts[2],
        a.out.display()
    );
    Ok(())
}
