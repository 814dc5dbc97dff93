//! `mmcgan instruct`: ask a running node to rank its areas for one instruction, through
//! its `rank_areas` service (the answer is its own, whoever else talks to the node),
//! and print the ranking.

use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use ros2_client::{Name, NodeName, NodeOptions, ServiceMapping, ServiceTypeName};

use mmcgan::node::core::source_name;
use mmcgan::ros::args::RosArgs;
use mmcgan::ros::dds;
use mmcgan::ros::msgs::{RankAreasRequest, RankAreasResponse, TargetAreaLikelihoodArray};

use crate::cli::InstructArgs;

pub fn run(a: InstructArgs, ros_args: &[String]) -> anyhow::Result<()> {
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    let ros = RosArgs::parse(ros_args)?;
    let base = format!("mmcgan_instruct_{}", std::process::id());
    let (name, ns) = ros.node_identity(&base, "/")?;
    let service = ros.resolve_topic(&format!("{}/rank_areas", a.node), &name, &ns)?;
    let ctx = dds::context().map_err(|e| anyhow!(e))?;
    let mut node = ctx
        .new_node(
            NodeName::new(&ns, &name).map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| anyhow!("cannot create a node: {e:?}"))?;
    let client = node
        .create_client::<RankAreasRequest, RankAreasResponse>(
            ServiceMapping::Enhanced,
            &Name::parse(&service).map_err(|e| anyhow!("service {service}: {e:?}"))?,
            &ServiceTypeName::new("mmcgan_msgs", "RankAreas"),
            dds::COMMANDS,
            dds::COMMANDS,
        )
        .map_err(|e| anyhow!("calling {service}: {e:?}"))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    rt.spawn(node.spinner().map_err(|e| anyhow!("{e:?}"))?.spin());
    let deadline = Duration::from_secs_f64(a.timeout);
    let started = Instant::now();
    let request = RankAreasRequest {
        instruction: a.instruction.clone(),
        context: a.context.clone().unwrap_or_default(),
    };
    let answer = rt.block_on(async {
        tokio::time::timeout(deadline, async {
            client.wait_for_service(&node).await;
            client
                .async_call_service(request)
                .await
                .map(|r| r.answer)
                .map_err(|e| anyhow!("calling {service}: {e:?}"))
        })
        .await
    });
    let ans = match answer {
        Ok(r) => r?,
        Err(_) => bail!(
            "no answer from {service} within {:.1} s: is `mmcgan node` running on this DDS domain ({}) as {}?",
            a.timeout,
            dds::domain_id().unwrap_or(0),
            a.node
        ),
    };
    let waited = started.elapsed();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&ans).context("encoding the answer")?
        );
    } else {
        print_table(&ans, waited);
    }
    drop(rt);
    if ans.status == TargetAreaLikelihoodArray::STATUS_ERROR {
        bail!("the node answered with an error: {}", ans.message);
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
