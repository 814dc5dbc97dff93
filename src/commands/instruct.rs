//! `mmcgan instruct`: ask a running node to rank its areas for one instruction, through
//! its `rank_areas` service (the answer is its own, whoever else talks to the node),
//! and print the ranking.

use std::time::Duration;

use anyhow::{Context as _, bail};

use mmcgan::interfaces::msgs::{RankAreasRequest, TargetAreaLikelihoodArray};
use mmcgan::node::core::source_name;
use mmcgan::ros::client::{Ranked, rank_areas};

use crate::cli::InstructArgs;

/// The timeout, checked: a positive number of seconds, at most a day.
pub fn timeout(a: &InstructArgs) -> anyhow::Result<Duration> {
    if !(a.timeout.is_finite() && a.timeout > 0.0 && a.timeout <= 86_400.0) {
        bail!("--timeout must be a positive number of seconds, at most 86400");
    }
    Ok(Duration::from_secs_f64(a.timeout))
}

pub fn run(a: InstructArgs, ros_args: &[String]) -> anyhow::Result<()> {
    let timeout = timeout(&a)?;
    let request = RankAreasRequest {
        instruction: a.instruction.clone(),
        context: a.context.clone().unwrap_or_default(),
    };
    let Ranked { answer, waited } = rank_areas(ros_args, Some(&a.node), request, timeout)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&answer).context("encoding the answer")?
        );
    } else {
        print_table(&answer, waited);
    }
    if answer.status == TargetAreaLikelihoodArray::STATUS_ERROR {
        bail!("the node answered with an error: {}", answer.message);
    }
    Ok(())
}

fn print_table(ans: &TargetAreaLikelihoodArray, waited: Duration) {
    println!(
        "instruction #{}: {:?}\ncontext: {:?}{}\nstatus: {} ({})",
        ans.sequence,
        ans.instruction,
        ans.context,
        if ans.context_defaulted {
            " (default)"
        } else {
            ""
        },
        ans.status_name(),
        ans.message
    );
    if !ans.unknown_words.is_empty() {
        println!("unknown words (ignored): {}", ans.unknown_words.join(", "));
    }
    if !ans.areas.is_empty() {
        println!(
            "{:>4}  {:<22} {:<8} {:>6} {:>6} {:>6} {:>6} {:>8}  class  camera height",
            "rank", "area", "kind", "p(A1)", "p(A2)", "p(A3)", "p(A4)", "A1+A2"
        );
    }
    for t in &ans.areas {
        let p = t.probabilities;
        println!(
            "{:>4}  {:<22} {:<8} {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:>8.3}  A{}     {:.3} m ({})",
            t.rank,
            t.area_id,
            t.furniture,
            p[0],
            p[1],
            p[2],
            p[3],
            t.binarised_score,
            t.predicted_class,
            t.camera_height,
            source_name(t.camera_height_source)
        );
    }
    for u in &ans.unscored {
        println!(
            "  not scored: {} ({}): {}",
            u.area_id, u.furniture, u.message
        );
    }
    println!(
        "answered in {:.2} ms inside the node; {:.0} ms here, discovery included",
        ans.latency_ms,
        waited.as_secs_f64() * 1e3
    );
}
