//! The node's DDS endpoints: its services, publications and subscription, with their
//! names and QoS (the table in [`super`]).

use super::{dds, NodeConfig, NodeError};
use crate::interfaces as ros;
use ros2_client::qos::{Durability, History};
use ros2_client::{Publisher, QosProfile, Server, ServiceMapping, Subscription};
use std::sync::Arc;

/// The node's DDS endpoints.
pub(super) struct Endpoints {
    /// The `allocate` service.
    pub(super) allocate: Arc<Server<ros::AllocateRequest, ros::AllocateResponse>>,
    /// The `submit_demonstrations` service.
    pub(super) submit:
        Arc<Server<ros::SubmitDemonstrationsRequest, ros::SubmitDemonstrationsResponse>>,
    /// The `model` publication.
    pub(super) model: Publisher<ros::Model>,
    /// The `status` publication.
    pub(super) status: Arc<Publisher<ros::StatusReport>>,
    /// The `demonstrations` subscription.
    pub(super) demonstrations: Subscription<ros::Demonstration>,
}

impl Endpoints {
    /// Create the node's services, then its publications, then its subscription, with
    /// the QoS of the table in [`super`].
    pub(super) fn create(
        node: &mut ros2_client::Node,
        cfg: &NodeConfig,
    ) -> Result<Self, NodeError> {
        let service_qos = reliable(Durability::Volatile, 1000);
        let allocate = server(node, cfg, "allocate", "Allocate", &service_qos)?;
        let submit = server(
            node,
            cfg,
            "submit_demonstrations",
            "SubmitDemonstrations",
            &service_qos,
        )?;
        let model_qos = reliable(Durability::TransientLocal, 1);
        let model = publisher(node, cfg, "model", "Model", &model_qos)?;
        let status_qos = reliable(Durability::Volatile, 50);
        let status = publisher(node, cfg, "status", "StatusReport", &status_qos)?;
        let demos_qos = QosProfile::subscription_default()
            .reliability_best_effort()
            .history(History::KeepLast { depth: 1000 });
        let demos_topic = topic(node, cfg, "demonstrations", "Demonstration", &demos_qos)?;
        let demonstrations = node
            .create_subscription::<ros::Demonstration>(&demos_topic, None)
            .map_err(dds("subscription demonstrations"))?;
        Ok(Endpoints {
            allocate: Arc::new(allocate),
            submit: Arc::new(submit),
            model,
            status: Arc::new(status),
            demonstrations,
        })
    }
}

/// A reliable QoS profile of the given durability, keeping the last `depth` samples.
fn reliable(durability: Durability, depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(ros2_client::qos::WhenFull::DEFAULT)
        .durability(durability)
        .history(History::KeepLast { depth })
}

/// The node's service `base`, of the `muster_interfaces` service type `ty`, with `qos`
/// for both its requests and its responses.
fn server<Req, Resp>(
    node: &mut ros2_client::Node,
    cfg: &NodeConfig,
    base: &str,
    ty: &str,
    qos: &QosProfile,
) -> Result<Server<Req, Resp>, NodeError>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.create_server(
        ServiceMapping::Enhanced,
        &cfg.name_of(base)?,
        &ros::service_type(ty),
        qos.clone(),
        qos.clone(),
    )
    .map_err(dds(&format!("service {base}")))
}

/// The node's topic `base`, of the `muster_interfaces` message type `ty`.
fn topic(
    node: &ros2_client::Node,
    cfg: &NodeConfig,
    base: &str,
    ty: &str,
    qos: &QosProfile,
) -> Result<rustdds::Topic, NodeError> {
    node.create_topic(&cfg.name_of(base)?, ros::message_type(ty), qos)
        .map_err(dds(&format!("topic {base}")))
}

/// A publisher on the node's topic `base` (see [`topic`]).
fn publisher<D: serde::Serialize>(
    node: &mut ros2_client::Node,
    cfg: &NodeConfig,
    base: &str,
    ty: &str,
    qos: &QosProfile,
) -> Result<Publisher<D>, NodeError> {
    let topic = topic(node, cfg, base, ty, qos)?;
    node.create_publisher(&topic, None)
        .map_err(dds(&format!("publisher {base}")))
}
