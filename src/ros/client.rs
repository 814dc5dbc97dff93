//! The planner's side of the node's `rank_areas` service: one request, its own answer,
//! whoever else talks to the node. `mmcgan instruct` is a thin wrapper; a Rust planner
//! can call [`rank_areas`] itself.

use std::time::{Duration, Instant};

use ros2_client::{Name, NodeName, NodeOptions, ServiceMapping, ServiceTypeName};

use crate::interfaces::msgs::{RankAreasRequest, RankAreasResponse, TargetAreaLikelihoodArray};
use crate::ros::args::{RosArgs, RosArgsError};
use crate::ros::dds::{self, DdsError};
use crate::ros::topics::DEFAULT_NODE_NAME;

/// Why a call got no answer. ros2-client's own errors are kept in the words their
/// types print (Debug).
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("the timeout must be positive")]
    ZeroTimeout,
    #[error(transparent)]
    RosArgs(#[from] RosArgsError),
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// Making the caller's node, its client or the runtime that spins it.
    #[error("{0}")]
    Setup(String),
    #[error("calling {service}: {why}")]
    Call { service: String, why: String },
    #[error(
        "no answer from {service} within {:.1} s: is `mmcgan node` running on this DDS domain ({domain}) as {node}?",
        timeout.as_secs_f64()
    )]
    Timeout {
        service: String,
        timeout: Duration,
        domain: u16,
        node: String,
    },
}

/// Where a call goes, from the ROS arguments alone (no DDS): the caller's node name
/// and namespace, and the service's resolved name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    pub caller: String,
    pub namespace: String,
    pub service: String,
}

/// Checks a call's arguments as [`rank_areas`] will use them: the ROS arguments, the
/// node's name (`node`, default [`DEFAULT_NODE_NAME`]) and the timeout.
pub fn plan(
    ros_args: &[String],
    node: Option<&str>,
    timeout: Duration,
) -> Result<Plan, ClientError> {
    if timeout.is_zero() {
        return Err(ClientError::ZeroTimeout);
    }
    let node_name = node.unwrap_or(DEFAULT_NODE_NAME);
    let ros = RosArgs::parse(ros_args)?;
    let base = format!("mmcgan_instruct_{}", std::process::id());
    let (caller, namespace) = ros.node_identity(&base, "/")?;
    let service = ros.resolve_topic(&format!("{node_name}/rank_areas"), &caller, &namespace)?;
    Ok(Plan {
        caller,
        namespace,
        service,
    })
}

/// A service call's answer and how long it took here, discovery included.
pub struct Ranked {
    pub answer: TargetAreaLikelihoodArray,
    pub waited: Duration,
}

/// Asks the node named `node` (relative to the caller's namespace, which `ros_args`
/// may set with `-r __ns:=/NS`; default [`DEFAULT_NODE_NAME`]) to rank its areas for
/// `request`, waiting at most `timeout` for the service to appear and answer.
pub fn rank_areas(
    ros_args: &[String],
    node: Option<&str>,
    request: RankAreasRequest,
    timeout: Duration,
) -> Result<Ranked, ClientError> {
    let node_name = node.unwrap_or(DEFAULT_NODE_NAME);
    let Plan {
        caller: name,
        namespace: ns,
        service,
    } = plan(ros_args, node, timeout)?;
    let ctx = dds::context()?;
    let mut dds_node = ctx
        .new_node(
            NodeName::new(&ns, &name).map_err(|e| ClientError::Setup(format!("{e:?}")))?,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| ClientError::Setup(format!("cannot create a node: {e:?}")))?;
    let call_error = |e: &dyn std::fmt::Debug| ClientError::Call {
        service: service.clone(),
        why: format!("{e:?}"),
    };
    let client = dds_node
        .create_client::<RankAreasRequest, RankAreasResponse>(
            ServiceMapping::Enhanced,
            &Name::parse(&service)
                .map_err(|e| ClientError::Setup(format!("service {service}: {e:?}")))?,
            &ServiceTypeName::new("mmcgan_msgs", "RankAreas"),
            dds::COMMANDS,
            dds::COMMANDS,
        )
        .map_err(|e| call_error(&e))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| ClientError::Setup(e.to_string()))?;
    rt.spawn(
        dds_node
            .spinner()
            .map_err(|e| ClientError::Setup(format!("{e:?}")))?
            .spin(),
    );
    let started = Instant::now();
    let answer = rt.block_on(async {
        tokio::time::timeout(timeout, async {
            client.wait_for_service(&dds_node).await;
            client
                .async_call_service(request)
                .await
                .map(|r| r.answer)
                .map_err(|e| call_error(&e))
        })
        .await
    });
    let waited = started.elapsed();
    drop(rt);
    match answer {
        Ok(r) => Ok(Ranked { answer: r?, waited }),
        Err(_) => Err(ClientError::Timeout {
            service,
            timeout,
            domain: dds::domain_id().unwrap_or(0),
            node: node_name.to_string(),
        }),
    }
}
