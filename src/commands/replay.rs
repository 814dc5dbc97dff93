//! `mmcgan replay`: the node's logic over a bag, offline. Messages are fed to the
//! same [`Core`] the node runs, in the order of their receive time, with the node's
//! clock set to that time, so a replay is deterministic (up to the latency field).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context as _, bail};

use mmcgan::bag::expected::{Accuracy, expected_of};
use mmcgan::bag::{BagReader, BagWriter};
use mmcgan::interfaces::cdr;
use mmcgan::interfaces::msgs::TargetAreaLikelihoodArray;
use mmcgan::model::predictor::Predictor;
use mmcgan::node::core::{Core, Level, Settings};
use mmcgan::node::event;
use mmcgan::ros::args::RosArgs;
use mmcgan::ros::topics::{DEFAULT_NODE_NAME, Topics, decode};

use crate::cli::ReplayArgs;

pub fn run(a: ReplayArgs, ros_args: &[String]) -> anyhow::Result<()> {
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
    let remaps = mmcgan::bag::parse_remaps(&a.remap)?;
    let reader = BagReader::open(&a.bag)?;
    for from in remaps.keys() {
        if !reader.info.topics.iter().any(|t| &t.name == from) {
            bail!("--remap: {from} is not a topic of {}", a.bag.display());
        }
    }
    // The node's topic names, as `mmcgan node` with the same ROS arguments resolves
    // them (namespace, node name, remaps).
    let ros = RosArgs::parse(ros_args)?;
    let (node_name, namespace) = ros.node_identity(DEFAULT_NODE_NAME, "/")?;
    let topics = Topics::resolve(&ros, &node_name, &namespace)?;
    let mut inputs = vec![None; reader.info.topics.len()];
    for (i, t) in reader.info.topics.iter().enumerate() {
        let name_in = remaps.get(&t.name).unwrap_or(&t.name);
        if let Some(input) = topics.input_of(name_in) {
            if input.type_name() != t.type_name {
                bail!(
                    "{}: topic {} is {}, the node reads {} on {name_in}",
                    a.bag.display(),
                    t.name,
                    t.type_name,
                    input.type_name()
                );
            }
            inputs[i] = Some(input);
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
    let predictor = Predictor::load_with(&a.models, &a.discriminator)
        .with_context(|| format!("loading the models in {}", a.models.display()))?;
    let areas = mmcgan::config::load_areas(&areas_path)?;
    println!(
        "areas from {} ({} area(s))",
        areas_path.display(),
        areas.areas.len()
    );
    let d_name = predictor.chosen.part.method.name();
    let frames = mmcgan::config::observation_frames(&predictor, &areas, &areas_path)?;
    let mut core = Core::new(
        predictor,
        areas_path.clone(),
        areas,
        frames,
        Settings::default(),
    )?;
    let started = Instant::now();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut bag = BagWriter::create(&out.join("answers"))?;
    let topic = bag.add_topic(
        &topics.answer,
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
            Some(input) => {
                // Named as the node names it (after --remap), as the node would log it.
                let e = decode(input, topics.name(input), &m.data, Instant::now());
                if let Some(ans) = event::apply(&mut core, e, now, false) {
                    counts[usize::from(ans.status.min(2))] += 1;
                    bag.write(topic, m.log_time_ns, &cdr::encode(&ans)?)?;
                    json += &serde_json::to_string(&ans)?;
                    json.push('\n');
                    if expected.is_some() {
                        answers.push(ans);
                    }
                }
            }
            None => skipped[m.topic] += 1,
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
        "discriminator": d_name,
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
