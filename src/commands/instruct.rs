//! `mmcgan instruct`: publish an instruction (and optionally a context) to a running
//! node, wait for its answer on /target_area_likelihood and print the ranking.

use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail};
use futures::StreamExt;
use ros2_client::{Name, NodeName, NodeOptions, Publisher};

use mmcgan::node::core::source_name;
use mmcgan::ros::args::RosArgs;
use mmcgan::ros::dds;
use mmcgan::ros::msgs::TargetAreaLikelihoodArray;

use crate::cli::InstructArgs;

pub fn run(a: InstructArgs, ros_args: &[String]) -> anyhow::Result<()> {
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    let ros = RosArgs::parse(ros_args)?;
    let base = format!("mmcgan_instruct_{}", std::process::id());
    let (name, ns) = ros.node_identity(&base, "/")?;
    let topic = |t: &str| ros.resolve_topic(t, &name, &ns);
    let (t_instruction, t_context, t_answer) = (
        topic("instruction")?,
        topic("context")?,
        topic(mmcgan::node::dispatch::ANSWER_TOPIC)?,
    );
    let ctx = dds::context().map_err(|e| anyhow!(e))?;
    let mut node = ctx
        .new_node(
            NodeName::new(&ns, &name).map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| anyhow!("cannot create a node: {e:?}"))?;
    let mk = |node: &mut ros2_client::Node, t: &str, ty| {
        node.create_topic(
            &Name::parse(t).map_err(|e| anyhow!("{t}: {e:?}"))?,
            ty,
            &dds::COMMANDS,
        )
        .map_err(|e| anyhow!("{t}: {e:?}"))
    };
    let ti = mk(&mut node, &t_instruction, dds::string_type())?;
    let tc = mk(&mut node, &t_context, dds::string_type())?;
    let ta = mk(&mut node, &t_answer, dds::answer_type())?;
    let pub_i: Publisher<String> = node
        .create_publisher(&ti, None)
        .map_err(|e| anyhow!("{e:?}"))?;
    let pub_c: Publisher<String> = node
        .create_publisher(&tc, None)
        .map_err(|e| anyhow!("{e:?}"))?;
    let sub = node
        .create_subscription::<TargetAreaLikelihoodArray>(&ta, Some(dds::COMMANDS))
        .map_err(|e| anyhow!("{e:?}"))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    rt.spawn(node.spinner().map_err(|e| anyhow!("{e:?}"))?.spin());
    let deadline = Duration::from_secs_f64(a.timeout);
    let started = Instant::now();
    let answer = rt.block_on(async {
        tokio::time::timeout(deadline, async {
            // The node must have matched us both ways, or the instruction is lost.
            pub_i.wait_for_subscription(&node).await;
            sub.wait_for_publisher(&node).await;
            if let Some(c) = &a.context {
                pub_c.wait_for_subscription(&node).await;
                pub_c
                    .async_publish(c.clone())
                    .await
                    .map_err(|e| anyhow!("publishing the context: {e:?}"))?;
                // Context and instruction travel on two topics with no order between
                // them; give the context a head start.
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            pub_i
                .async_publish(a.instruction.clone())
                .await
                .map_err(|e| anyhow!("publishing the instruction: {e:?}"))?;
            let mut s = std::pin::pin!(sub.async_stream());
            while let Some(r) = s.next().await {
                match r {
                    Ok((ans, _)) if ans.instruction == a.instruction => return Ok(ans),
                    Ok(_) => {}
                    Err(e) => eprintln!("warning: an answer could not be decoded: {e:?}"),
                }
            }
            Err(anyhow!("the answer stream ended"))
        })
        .await
    });
    let ans = match answer {
        Ok(r) => r?,
        Err(_) => bail!(
            "no answer on {t_answer} within {:.1} s: is `mmcgan node` running on this DDS domain ({}), with {t_instruction} reaching it?",
            a.timeout,
            dds::domain_id().unwrap_or(0)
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
