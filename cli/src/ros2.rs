//! `muster ros2`: the fleet as a ROS 2 node (services, topics) over DDS (docs/ros2.md).

use anyhow::{bail, Context, Result};
use muster_cli::args::ZenohArgs;
#[cfg(feature = "ros2")]
use muster_ros2::{DiscoveryRange, NodeConfig};
#[cfg(feature = "ros2")]
use std::time::Duration;

/// Offer a fleet to a ROS 2 graph: the services `<ns>/<node>/allocate` and
/// `<ns>/<node>/submit_demonstrations`, the subscription `<ns>/<node>/demonstrations`, and
/// the topics `<ns>/<node>/model` (reliable, transient local: a late subscriber gets the
/// current model at once) and `<ns>/<node>/status`, with the types of the
/// muster_interfaces package (ros2/muster_interfaces). The node joins the fleet like any
/// zenoh client (the options below) and speaks DDS (RustDDS) to the ROS 2 graph: no ROS
/// installation is needed.
///
/// ROS 2's own settings apply: `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`
/// (`LOCALHOST` keeps all DDS traffic on loopback), `ROS_LOCALHOST_ONLY`, and
/// `--ros-args -r __node:=NAME -r __ns:=/NAMESPACE`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Fleet name.
    #[arg(long, env = "MUSTER_FLEET", default_value = "default")]
    pub fleet: String,
    /// The node's name.
    #[arg(long, default_value = "muster")]
    pub node_name: String,
    /// The node's namespace.
    #[arg(long, default_value = "/")]
    pub namespace: String,
    /// DDS domain, 0 to 232.
    #[arg(long, env = "ROS_DOMAIN_ID", default_value_t = 0)]
    pub domain_id: u16,
    /// How far DDS discovery reaches: SUBNET (ROS 2's default) or LOCALHOST (default:
    /// from ROS_AUTOMATIC_DISCOVERY_RANGE, else ROS_LOCALHOST_ONLY, else SUBNET).
    #[arg(long)]
    pub discovery_range: Option<String>,
    /// Time allowed for an allocation beyond the request's own time limit, ms.
    #[arg(long, default_value_t = 5000)]
    pub reply_margin_ms: u64,
    /// Time allowed for the learner to acknowledge a submission, ms.
    #[arg(long, default_value_t = 10_000)]
    pub submit_timeout_ms: u64,
    /// Most service calls forwarded to the fleet at once (the rest wait, in order).
    #[arg(long, default_value_t = 256)]
    pub max_in_flight: usize,
    /// How often the node publishes its own status report, ms (0: never).
    #[arg(long, default_value_t = 1000)]
    pub status_interval_ms: u64,
    /// Also offer the services and the model topic natively on zenoh in rmw_zenoh's layout
    /// (key expressions with type name and RIHS01 hash, liveliness tokens, CDR payloads),
    /// for ROS 2 nodes on rmw_zenoh that share the fleet's zenoh network (docs/ros2.md).
    #[arg(long)]
    pub rmw_zenoh: bool,
    /// ROS 2 arguments, as `ros2 run` passes them: `-r __node:=NAME`, `-r __ns:=/NS`.
    #[arg(long = "ros-args", num_args = 1.., allow_hyphen_values = true, value_name = "ARG")]
    pub ros_args: Vec<String>,
}

/// Apply `--ros-args` remappings of the node's name and namespace.
#[cfg_attr(not(feature = "ros2"), allow(dead_code))]
fn apply_ros_args(args: &[String], name: &mut String, namespace: &mut String) -> Result<()> {
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "-r" | "--remap" => {
                let rule = it
                    .next()
                    .context("--ros-args -r needs a rule, e.g. __node:=name")?;
                match rule.split_once(":=") {
                    Some(("__node" | "__name", v)) => *name = v.to_string(),
                    Some(("__ns", v)) => *namespace = v.to_string(),
                    _ => bail!("--ros-args -r {rule}: only __node:= and __ns:= are supported"),
                }
            }
            "--" | "--ros-args" => {}
            other => {
                bail!("--ros-args {other}: only -r __node:=NAME and -r __ns:=/NS are supported")
            }
        }
    }
    Ok(())
}

/// Without the `ros2` feature: say how to get it.
#[cfg(not(feature = "ros2"))]
pub fn run(_a: Args) -> Result<()> {
    bail!(
        "this muster was built without ROS 2 support (the DDS stack is optional); \
         build it with the `ros2` feature: cargo run --release --features ros2 -- ros2 ..."
    )
}

#[cfg(feature = "ros2")]
pub fn run(a: Args) -> Result<()> {
    let (mut name, mut namespace) = (a.node_name.clone(), a.namespace.clone());
    apply_ros_args(&a.ros_args, &mut name, &mut namespace)?;
    if a.domain_id > 232 {
        bail!("domain id {}: ROS 2 allows 0 to 232", a.domain_id);
    }
    let range = match &a.discovery_range {
        Some(r) => r.parse::<DiscoveryRange>()?,
        None => DiscoveryRange::from_env()?,
    };
    let cfg = NodeConfig {
        name,
        namespace,
        domain_id: a.domain_id,
        range,
        fleet: a.fleet.clone(),
        reply_margin: Duration::from_millis(a.reply_margin_ms),
        submit_timeout: Duration::from_millis(a.submit_timeout_ms),
        max_in_flight: a.max_in_flight,
        status_interval: Duration::from_millis(a.status_interval_ms),
        rmw_zenoh: a.rmw_zenoh,
    };
    let stop = muster_cli::process::stop_flag()?;
    muster_ros2::run(cfg, a.zenoh.to_config().config()?, stop)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_args_remap_the_node_name_and_namespace() {
        let (mut n, mut ns) = ("muster".to_string(), "/".to_string());
        let args: Vec<String> = ["-r", "__node:=alloc", "--remap", "__ns:=/robots"]
            .map(String::from)
            .to_vec();
        apply_ros_args(&args, &mut n, &mut ns).unwrap();
        assert_eq!((n.as_str(), ns.as_str()), ("alloc", "/robots"));
        let bad: Vec<String> = ["-p", "x:=1"].map(String::from).to_vec();
        assert!(apply_ros_args(&bad, &mut n, &mut ns).is_err());
        let bad: Vec<String> = ["-r", "chatter:=talk"].map(String::from).to_vec();
        assert!(apply_ros_args(&bad, &mut n, &mut ns).is_err());
    }
}
