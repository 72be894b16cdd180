//! The node's services and its model topic natively on zenoh, in rmw_zenoh's layout
//! (`muster ros2 --rmw-zenoh`), so that a ROS 2 node on rmw_zenoh reaches muster through
//! a zenoh router with no DDS at all.
//!
//! On the fleet's own zenoh session the node declares (with [`crate::rmw_zenoh`]):
//!
//! * a liveliness token for the node (`NN`), and one per entity (`SS` for each service
//!   server, `MP` for the model publisher), as rmw_zenoh's graph cache reads them;
//! * for each service a complete queryable on `<domain>/<ns>/<node>/<service>/<type>/
//!   <RIHS01 hash>`: the query's payload is the CDR request (4-byte encapsulation header),
//!   its attachment the client's sequence number, timestamp and GID; the reply is the CDR
//!   response with an attachment that echoes the sequence number and the client's GID;
//! * a publisher of the model on `<domain>/<ns>/<node>/model/<type>/<hash>`, each sample
//!   with an attachment of its own sequence number, timestamp and the publisher's GID.
//!
//! Requests are answered on the blocking pool of the node's runtime, several at once. A
//! payload that is not a CDR request of the service's type gets the service's response
//! with `ok = false` and `error_kind` `parse_error`; a query without a readable
//! attachment is answered with a zeroed one.
//!
//! Not done: the model is published without history (rmw_zenoh's transient local uses
//! zenoh-ext's advanced publisher, with a cache that late subscribers query); this mode
//! is checked against the layout as documented and derived (docs/ros2.md), not against a
//! running rmw_zenoh.

use crate::interfaces as ros;
use crate::node::NodeError;
use crate::rmw_zenoh::{self, Attachment, EntityKind, NodeIds};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;
use zenoh::Wait;

fn zerr(what: &str) -> impl FnOnce(zenoh::Error) -> NodeError + '_ {
    move |e| NodeError::Fleet(muster_services::transport::net::zerr(what, e))
}

fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// What the node declared on zenoh; dropping it undeclares everything.
pub struct Native {
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    _services: Vec<zenoh::query::Queryable<()>>,
    model: zenoh::pubsub::Publisher<'static>,
    model_gid: [u8; 16],
    model_seq: AtomicI64,
}

/// The names of the node in rmw_zenoh's keys.
pub struct Names {
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub domain: u32,
    /// The node's namespace, `/` or `/a/b`.
    pub namespace: String,
    /// The node's name.
    pub name: String,
}

impl Names {
    fn fq(&self, base: &str) -> String {
        format!(
            "{}/{}/{base}",
            self.namespace.trim_end_matches('/'),
            self.name
        )
    }
}

/// A service's handler: a request in, its response out (run on the blocking pool).
pub type Handler<Req, Resp> = Arc<dyn Fn(Req) -> Resp + Send + Sync>;

/// The services the node offers natively, and how a refused payload is answered.
pub struct Services {
    /// `Allocate`.
    pub allocate: Handler<ros::AllocateRequest, ros::AllocateResponse>,
    /// `SubmitDemonstrations`.
    pub submit: Handler<ros::SubmitDemonstrationsRequest, ros::SubmitDemonstrationsResponse>,
}

impl Native {
    /// Declare the node, its services and its model publisher on `session`.
    pub fn declare(
        session: &zenoh::Session,
        names: &Names,
        services: Services,
        rt: tokio::runtime::Handle,
    ) -> Result<Native, NodeError> {
        let zid = session.zid().to_string();
        let ids = NodeIds {
            domain: names.domain,
            zid: &zid,
            nid: 0,
            enclave: "",
            namespace: &names.namespace,
            name: &names.name,
        };
        let mut tokens = vec![session
            .liveliness()
            .declare_token(rmw_zenoh::node_token(&ids))
            .wait()
            .map_err(zerr("liveliness token"))?];
        let service_qos = rmw_zenoh::qos_string(true, false, 10);
        let mut queryables = Vec::new();
        let mut eid = 0;
        let mut serve =
            |name: &str, ty: &str, q: zenoh::query::Queryable<()>| -> Result<(), NodeError> {
                eid += 1;
                let token = rmw_zenoh::entity_token(
                    &ids,
                    eid,
                    EntityKind::ServiceServer,
                    &names.fq(name),
                    &rmw_zenoh::service_dds_type(ty),
                    &rmw_zenoh::service_hash(ty),
                    &service_qos,
                );
                tokens.push(
                    session
                        .liveliness()
                        .declare_token(token)
                        .wait()
                        .map_err(zerr("liveliness token"))?,
                );
                queryables.push(q);
                Ok(())
            };
        let key = |name: &str, ty: &str| {
            rmw_zenoh::data_key(
                names.domain,
                &names.fq(name),
                &rmw_zenoh::service_dds_type(ty),
                &rmw_zenoh::service_hash(ty),
            )
        };
        let q = queryable(
            session,
            key("allocate", "Allocate"),
            services.allocate,
            rt.clone(),
            |e| ros::AllocateResponse {
                error_kind: "parse_error".into(),
                error_message: e,
                ..Default::default()
            },
        )?;
        serve("allocate", "Allocate", q)?;
        let q = queryable(
            session,
            key("submit_demonstrations", "SubmitDemonstrations"),
            services.submit,
            rt,
            |e| ros::SubmitDemonstrationsResponse {
                error_kind: "parse_error".into(),
                error_message: e,
                ..Default::default()
            },
        )?;
        serve("submit_demonstrations", "SubmitDemonstrations", q)?;

        let model_key = rmw_zenoh::data_key(
            names.domain,
            &names.fq("model"),
            &rmw_zenoh::message_dds_type("Model"),
            &rmw_zenoh::message_hash("Model"),
        );
        let model_token = rmw_zenoh::entity_token(
            &ids,
            eid + 1,
            EntityKind::Publisher,
            &names.fq("model"),
            &rmw_zenoh::message_dds_type("Model"),
            &rmw_zenoh::message_hash("Model"),
            &rmw_zenoh::qos_string(true, true, 1),
        );
        let model_gid = rmw_zenoh::gid(&model_token);
        tokens.push(
            session
                .liveliness()
                .declare_token(model_token)
                .wait()
                .map_err(zerr("liveliness token"))?,
        );
        let model = session
            .declare_publisher(model_key)
            .wait()
            .map_err(zerr("model publisher"))?;
        Ok(Native {
            _tokens: tokens,
            _services: queryables,
            model,
            model_gid,
            model_seq: AtomicI64::new(0),
        })
    }

    /// Publish a model on the native model topic.
    pub fn publish_model(&self, m: &ros::Model) {
        let att = Attachment {
            sequence_number: self.model_seq.fetch_add(1, Ordering::Relaxed) + 1,
            source_timestamp: now_ns(),
            gid: self.model_gid,
        };
        if let Err(e) = self
            .model
            .put(rmw_zenoh::encode(m))
            .attachment(att.encode().to_vec())
            .wait()
        {
            tracing::warn!(error = %e, "could not publish the model on zenoh");
        }
    }
}

/// A complete queryable on `key` that decodes each request, answers it with `handler` on
/// the blocking pool and replies with the CDR response and the echoed attachment.
fn queryable<Req, Resp>(
    session: &zenoh::Session,
    key: String,
    handler: Handler<Req, Resp>,
    rt: tokio::runtime::Handle,
    refused: fn(String) -> Resp,
) -> Result<zenoh::query::Queryable<()>, NodeError>
where
    Req: DeserializeOwned + Send + 'static,
    Resp: Serialize + Send + 'static,
{
    session
        .declare_queryable(key)
        .complete(true)
        .callback(move |query| {
            let handler = handler.clone();
            rt.spawn_blocking(move || {
                let client = query
                    .attachment()
                    .and_then(|a| Attachment::decode(&a.to_bytes()).ok());
                let resp = match query.payload().map(|p| p.to_bytes()) {
                    Some(bytes) => match rmw_zenoh::decode::<Req>(&bytes) {
                        Ok(req) => handler(req),
                        Err(e) => refused(format!("not a CDR request of this service: {e}")),
                    },
                    None => refused("a request without a payload".into()),
                };
                let att = Attachment {
                    sequence_number: client.map_or(0, |a| a.sequence_number),
                    source_timestamp: now_ns(),
                    gid: client.map_or([0; 16], |a| a.gid),
                };
                if let Err(e) = query
                    .reply(query.key_expr().clone(), rmw_zenoh::encode(&resp))
                    .attachment(att.encode().to_vec())
                    .wait()
                {
                    tracing::warn!(error = %e, "could not reply to a zenoh-native call");
                }
            });
        })
        .wait()
        .map_err(zerr("queryable"))
}
