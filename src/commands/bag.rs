//! `mmcgan bag ...`: rosbag2 bags.

use anyhow::Context as _;

use mmcgan::bag::{BagError, BagReader};
#[cfg(feature = "train")]
use mmcgan::dataset::scenario::{SynthOptions, synth};
use mmcgan::ros::bag_dds;

use crate::cli::{BagCommand, DamageArg};

pub fn run(c: BagCommand) -> anyhow::Result<()> {
    match c {
        BagCommand::Info { bag, on_damage } => info(&bag, on_damage),
        #[cfg(feature = "train")]
        BagCommand::Synth(a) => {
            let o = SynthOptions {
                seed: a.seed,
                scenario: a.scenario,
                areas: a.areas,
                instructions: a.instructions,
                depth_hz: a.depth_hz,
                dwell_s: a.dwell,
            };
            let r = synth(&a.out, &o)?;
            print!("{}", r.info);
            println!(
                "Areas:             {} (areas file {})",
                r.areas.join(", "),
                a.out.join("areas.toml").display()
            );
            println!(
                "Expected classes:  {} instruction(s) x {} area(s) in custom_data {}",
                r.expected.len(),
                r.areas.len(),
                mmcgan::bag::expected::EXPECTED_KEY
            );
            Ok(())
        }
        BagCommand::Play(a) => Ok(bag_dds::play(bag_dds::PlayArgs {
            bag: a.bag,
            rate: a.rate,
            clock: a.clock,
            loop_: a.loop_,
            topics: a.topics,
            delay: a.delay,
            on_damage: a.on_damage.into(),
            timing: a.timing,
            remap: a.remap,
        })?),
        BagCommand::Record(a) => Ok(bag_dds::record(bag_dds::RecordArgs {
            out: a.out,
            topics: a.topics,
            duration: a.duration,
            max_messages: a.max_messages,
        })?),
    }
}

fn info(bag: &std::path::Path, on_damage: DamageArg) -> anyhow::Result<()> {
    let r = BagReader::open(bag)?;
    // Every message is read, so a damaged file or a wrong count shows here rather
    // than at replay.
    let summary = r
        .for_each(on_damage.into(), |_| Ok::<(), BagError>(()))
        .with_context(|| format!("reading {}", bag.display()))?;
    print!("{}", r.info);
    if !r.info.custom_data.is_empty() {
        let keys: Vec<&str> = r.info.custom_data.keys().map(String::as_str).collect();
        println!("Custom data:       {}", keys.join(", "));
    }
    if summary.complete() {
        println!("Read:              all {} messages", summary.read());
        Ok(())
    } else {
        println!(
            "Read:              {} of {} messages; damage:",
            summary.read(),
            r.info.message_count
        );
        for d in &summary.damage {
            println!("  {d}");
        }
        anyhow::bail!(
            "{}: damaged ({} of {} messages readable)",
            bag.display(),
            summary.read(),
            r.info.message_count
        )
    }
}
