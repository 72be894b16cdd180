//! rmw_zenoh's key expressions: the data key of a topic or service, the liveliness tokens
//! that announce nodes and their endpoints, and the compact QoS text inside those tokens.
//!
//! The layout is rmw_zenoh_cpp's (the Zenoh RMW of Jazzy and Kilted), read from its rolling
//! branch's `docs/design.md` ("Topic and Service name mapping to Zenoh key expressions", "Graph
//! Cache") and `rmw_zenoh_cpp/src/detail/liveliness_utils.cpp` (`TopicInfo`, `Entity`,
//! `mangle_name`, `qos_to_keyexpr`) and `qos.cpp` (the default profile); ros2-client's
//! `zenoh_backend/{keyexpr,qos_encoding}.rs` was read for comparison. The examples in the
//! tests are design.md's. None of it has been tested against a live rmw_zenoh here.
//!
//! * data key: `<domain>/<name>/<dds type>/<type hash>`, the name being the fully qualified
//!   topic or service name without its leading (and any trailing) `/`, inner `/` kept;
//! * liveliness token: `@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<namespace>/
//!   <node>` for a node (whose `eid` is its `nid`), and for an endpoint the same followed by
//!   `/<name>/<dds type>/<type hash>/<qos>`; every part from the enclave on is "mangled":
//!   each `/` written as `%`, so the default enclave and namespace `/` are `%`, and the
//!   topic `/muster/allocate` is `%muster%allocate`. An empty part is written `%` too (a
//!   Zenoh key cannot hold an empty chunk; rmw_zenoh itself never has one).

/// The admin space of rmw_zenoh's liveliness tokens.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// rmw_zenoh's default history depth (`RMW_ZENOH_DEFAULT_HISTORY_DEPTH` in `qos.cpp`): the
/// depth a profile asking for depth 0 ("system default") gets, left out of the QoS text.
pub const DEFAULT_DEPTH: u32 = 42;

/// The kind of entity a liveliness token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EntityKind {
    /// `NN`: a node.
    Node,
    /// `MP`: a message publisher.
    Publisher,
    /// `MS`: a message subscription.
    Subscription,
    /// `SS`: a service server.
    ServiceServer,
    /// `SC`: a service client.
    ServiceClient,
}

impl EntityKind {
    /// The token's code for the kind (`NN`, `MP`, `MS`, `SS`, `SC`).
    pub fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::ServiceServer => "SS",
            EntityKind::ServiceClient => "SC",
        }
    }
}

/// A name as a single chunk of a liveliness token: each `/` written as `%`; an empty name
/// is `%`.
pub fn mangle(part: &str) -> String {
    if part.is_empty() {
        "%".to_string()
    } else {
        part.replace('/', "%")
    }
}

/// The data key of a topic or service:
/// `data_key(0, "/muster/allocate", "muster_interfaces::srv::dds_::Allocate_", "RIHS01_…")`
/// is `0/muster/allocate/muster_interfaces::srv::dds_::Allocate_/RIHS01_…`.
pub fn data_key(domain: u32, name: &str, dds_type: &str, type_hash: &str) -> String {
    let name = name.strip_prefix('/').unwrap_or(name);
    let name = name.strip_suffix('/').unwrap_or(name);
    format!("{domain}/{name}/{dds_type}/{type_hash}")
}

/// The node a token belongs to: what its node's token and its endpoints' tokens share.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeIds<'a> {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The Zenoh session id as text (`session.zid().to_string()`: lowercase hex).
    pub zid: &'a str,
    /// The node's id within the session (rmw_zenoh counts from 0).
    pub nid: u64,
    /// The SROS enclave (`/` by default).
    pub enclave: &'a str,
    /// The node's namespace (`/` for none).
    pub namespace: &'a str,
    /// The node's name.
    pub name: &'a str,
}

/// The token of the node itself (kind `NN`, entity id = node id):
/// `@ros2_lv/0/<zid>/0/0/NN/%/%/muster`.
pub fn node_token(node: &NodeIds) -> String {
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{}/{}/{}/{}/{}",
        node.domain,
        node.zid,
        node.nid,
        node.nid,
        EntityKind::Node.code(),
        mangle(node.enclave),
        mangle(node.namespace),
        mangle(node.name)
    )
}

/// The token of an endpoint of a node (publisher, subscription, service server or client):
/// the node's chunks with the endpoint's id and kind, then the mangled fully qualified
/// `name`, the DDS type name, the type hash and the QoS text ([`qos_string`]).
///
/// # Panics
/// If `kind` is [`EntityKind::Node`] (use [`node_token`]).
pub fn entity_token(
    node: &NodeIds,
    eid: u64,
    kind: EntityKind,
    name: &str,
    dds_type: &str,
    type_hash: &str,
    qos: &str,
) -> String {
    assert_ne!(kind, EntityKind::Node, "a node's token is node_token's");
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{eid}/{}/{}/{}/{}/{}/{}/{}/{qos}",
        node.domain,
        node.zid,
        node.nid,
        kind.code(),
        mangle(node.enclave),
        mangle(node.namespace),
        mangle(node.name),
        mangle(name),
        mangle(dds_type),
        mangle(type_hash),
    )
}

/// The QoS text of a liveliness token, as rmw_zenoh's `qos_to_keyexpr` writes it:
///
/// `<reliability>:<durability>:<history>,<depth>:<deadline s>,<deadline ns>:<lifespan s>,
/// <lifespan ns>:<liveliness>,<lease s>,<lease ns>`
///
/// where each value is the number of its `rmw_qos_*_policy_e` / duration, and is left empty
/// when it equals rmw_zenoh's default profile (`qos.cpp`: reliable, volatile, keep-last,
/// depth 42, infinite deadline, lifespan and lease, automatic liveliness). So only a best
/// effort reliability (`2`), a transient-local durability (`1`) and a depth other than 42
/// appear here, the rest being rmw_zenoh's defaults: `qos_string(true, false, 10)` is
/// `::,10:,:,:,,`, `qos_string(false, true, 1)` is `2:1:,1:,:,:,,`. A depth of 0 means
/// "system default", which rmw_zenoh turns into 42 before writing the token.
///
/// Taken from rmw_zenoh_cpp's `liveliness_utils.cpp` (`qos_to_keyexpr`) and `qos.cpp`
/// (`QoS::QoS`, `best_available_qos`) as found on its rolling branch (a snapshot of October
/// 2024 and a later one agree), and design.md's examples; the jazzy and kilted branches were
/// not read separately. ros2-client's `qos_encoding.rs` agrees except that it always writes
/// the depth. Not tested against a live rmw_zenoh.
pub fn qos_string(reliable: bool, transient_local: bool, depth: u32) -> String {
    let reliability = if reliable { "" } else { "2" };
    let durability = if transient_local { "1" } else { "" };
    let depth = if depth == 0 || depth == DEFAULT_DEPTH {
        String::new()
    } else {
        depth.to_string()
    };
    format!("{reliability}:{durability}:,{depth}:,:,:,,")
}

#[cfg(test)]
mod tests {
    use super::*;

    const STRING_HASH: &str =
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
    const ADD_TWO_INTS_HASH: &str =
        "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a";

    #[test]
    fn data_keys_follow_the_design_examples() {
        assert_eq!(
            data_key(0, "/chatter", "std_msgs::msg::dds_::String_", STRING_HASH),
            format!("0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}")
        );
        assert_eq!(
            data_key(
                0,
                "/robot1/chatter",
                "std_msgs::msg::dds_::String_",
                STRING_HASH
            ),
            format!("0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}")
        );
        assert_eq!(
            data_key(
                2,
                "/add_two_ints",
                "example_interfaces::srv::dds_::AddTwoInts_",
                ADD_TWO_INTS_HASH
            ),
            format!(
                "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/{ADD_TWO_INTS_HASH}"
            )
        );
    }

    #[test]
    fn tokens_follow_the_design_examples() {
        let listener = NodeIds {
            domain: 2,
            zid: "aac3178e146ba6f1fc6e6a4085e77f21",
            nid: 0,
            enclave: "/",
            namespace: "/",
            name: "listener",
        };
        assert_eq!(
            node_token(&listener),
            "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
        );
        assert_eq!(
            entity_token(
                &listener,
                10,
                EntityKind::Subscription,
                "/chatter",
                "std_msgs::msg::dds_::String_",
                STRING_HASH,
                &qos_string(true, false, 10)
            ),
            format!(
                "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/\
                 std_msgs::msg::dds_::String_/{STRING_HASH}/::,10:,:,:,,"
            )
        );
        let talker = NodeIds {
            zid: "8b20917502ee955ac4476e0266340d5c",
            name: "talker",
            ..listener.clone()
        };
        assert_eq!(
            entity_token(
                &talker,
                10,
                EntityKind::Publisher,
                "/chatter",
                "std_msgs::msg::dds_::String_",
                STRING_HASH,
                &qos_string(true, false, 7)
            ),
            format!(
                "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/\
                 std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
            )
        );
        let server = NodeIds {
            zid: "f9980ee0495eaafb3e38f0d19e2eae12",
            name: "add_two_ints_server",
            ..listener
        };
        assert_eq!(
            entity_token(
                &server,
                10,
                EntityKind::ServiceServer,
                "/add_two_ints",
                "example_interfaces::srv::dds_::AddTwoInts_",
                ADD_TWO_INTS_HASH,
                &qos_string(true, false, 10)
            ),
            format!(
                "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/\
                 %add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/{ADD_TWO_INTS_HASH}/\
                 ::,10:,:,:,,"
            )
        );
    }

    #[test]
    fn names_are_mangled() {
        assert_eq!(mangle("/"), "%");
        assert_eq!(mangle(""), "%");
        assert_eq!(mangle("/robot1/chatter"), "%robot1%chatter");
        let node = NodeIds {
            domain: 7,
            zid: "ab",
            nid: 3,
            enclave: "",
            namespace: "/fleet/a",
            name: "muster",
        };
        assert_eq!(node_token(&node), "@ros2_lv/7/ab/3/3/NN/%/%fleet%a/muster");
        let t = entity_token(
            &node,
            5,
            EntityKind::ServiceClient,
            "/fleet/a/allocate",
            "T",
            "H",
            "q",
        );
        assert_eq!(
            t,
            "@ros2_lv/7/ab/3/5/SC/%/%fleet%a/muster/%fleet%a%allocate/T/H/q"
        );
    }

    #[test]
    fn qos_strings() {
        assert_eq!(qos_string(true, false, 10), "::,10:,:,:,,");
        assert_eq!(qos_string(true, false, 42), "::,:,:,:,,");
        assert_eq!(qos_string(true, false, 0), "::,:,:,:,,");
        assert_eq!(qos_string(false, false, 5), "2::,5:,:,:,,");
        assert_eq!(qos_string(true, true, 1), ":1:,1:,:,:,,");
        assert_eq!(qos_string(false, true, 1), "2:1:,1:,:,:,,");
        // Six ':'-separated groups, as rmw_zenoh's keyexpr_to_qos requires.
        assert_eq!(qos_string(false, true, 3).split(':').count(), 6);
    }

    #[test]
    #[should_panic]
    fn a_node_is_not_an_endpoint() {
        let node = NodeIds {
            domain: 0,
            zid: "a",
            nid: 0,
            enclave: "/",
            namespace: "/",
            name: "n",
        };
        entity_token(&node, 0, EntityKind::Node, "/x", "T", "H", "q");
    }
}
