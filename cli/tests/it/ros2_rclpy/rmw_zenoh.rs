//! `muster ros2 --rmw-zenoh` with a plain zenoh peer calling the node as an rmw_zenoh
//! node would: keys from rosidl's hashes, payloads serialised and read by rclpy.

use super::*;
use zenoh::Wait;

/// The RIHS01 hash rosidl wrote for `type_name` (e.g. `muster_interfaces/srv/Allocate`)
/// into the generated package's type description `file`.
fn rosidl_hash(file: &str, type_name: &str) -> String {
    let env = std::env::var("MUSTER_ROS2_ENV").unwrap();
    let share = Path::new(&env)
        .parent()
        .unwrap()
        .join("muster_interfaces/share/muster_interfaces");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(share.join(file)).unwrap()).unwrap();
    doc["type_hashes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["type_name"] == type_name)
        .unwrap()["hash_string"]
        .as_str()
        .unwrap()
        .to_string()
}

/// rclpy's CDR helper (cli/tests/ros2/cdr.py).
fn cdr(ros: &Ros, args: &[&str]) -> String {
    let out = Command::new(&ros.python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros2/cdr.py"))
        .args(args)
        .envs(ros.vars.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cdr.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// `bytes` as lowercase hexadecimal digits.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The bytes of the hexadecimal digits `s`.
fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The processes of the rmw_zenoh test: the node with `--rmw-zenoh`, the allocator z1
/// and the learner (stopped in that order).
struct ZenohFleet {
    _node: Proc,
    _alloc: Proc,
    _learner: Proc,
}

/// Start the learner at `learner_at`, the allocator z1 at `alloc_at` and the node with
/// `--rmw-zenoh` at `node_at`, on `domain`.
fn start_zenoh_fleet(
    fleet: &str,
    domain: u32,
    learner_at: &str,
    alloc_at: &str,
    node_at: &str,
) -> ZenohFleet {
    let z = ["--fleet", fleet, "--no-multicast-scouting"];
    let learner = muster(&[&["serve", "learner"][..], &z, &["-l", learner_at]].concat());
    let alloc = muster(
        &[
            &["serve", "allocator", "--id", "z1"][..],
            &z,
            &["-e", learner_at, "-l", alloc_at],
        ]
        .concat(),
    );
    let d = domain.to_string();
    let node = Proc(
        Command::new(MUSTER)
            .args([
                "ros2",
                "--rmw-zenoh",
                "--domain-id",
                &d,
                "--discovery-range",
                "LOCALHOST",
            ])
            .args(["-e", learner_at, "-e", alloc_at, "-l", node_at])
            .args(z)
            .env("MUSTER_LOG", "warn,zenoh=error,rustdds=off,ros2_client=off")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    ZenohFleet {
        _node: node,
        _alloc: alloc,
        _learner: learner,
    }
}

/// The graph: the node's token and its service server's and model publisher's, as
/// rmw_zenoh writes them (with the hashes `h_alloc` and `h_model`).
fn the_graph_shows_the_node(session: &zenoh::Session, domain: u32, h_alloc: &str, h_model: &str) {
    let t0 = Instant::now();
    let mut tokens: Vec<String> = Vec::new();
    while t0.elapsed() < Duration::from_secs(20) {
        let replies = session
            .liveliness()
            .get(format!("@ros2_lv/{domain}/**"))
            .wait()
            .unwrap();
        tokens = std::iter::from_fn(|| replies.recv().ok())
            .filter_map(|r| r.result().ok().map(|s| s.key_expr().as_str().to_string()))
            .collect();
        if tokens.len() >= 4 {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        tokens.iter().any(|t| t.ends_with("/NN/%/%/muster")),
        "{tokens:?}"
    );
    let ss = format!(
        "/SS/%/%/muster/%muster%allocate/muster_interfaces::srv::dds_::Allocate_/{h_alloc}/"
    );
    assert!(
        tokens.iter().any(|t| t.contains(&ss)),
        "no {ss} in {tokens:?}"
    );
    let mp =
        format!("/MP/%/%/muster/%muster%model/muster_interfaces::msg::dds_::Model_/{h_model}/");
    assert!(
        tokens.iter().any(|t| t.contains(&mp)),
        "no {mp} in {tokens:?}"
    );
}

/// A service call as rmw_zenoh makes it: a query on `key` with `payload` and the
/// attachment `att`. Returns the reply's payload and attachment.
fn rmw_call(
    session: &zenoh::Session,
    key: &str,
    att: &[u8],
    payload: Vec<u8>,
) -> (Vec<u8>, Vec<u8>) {
    let replies = session
        .get(key)
        .payload(payload)
        .attachment(att.to_vec())
        .target(zenoh::query::QueryTarget::AllComplete)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(10))
        .wait()
        .unwrap();
    let reply = replies.recv().expect("a reply");
    let sample = reply.result().expect("a sample, not an error");
    let a = sample
        .attachment()
        .expect("an attachment")
        .to_bytes()
        .into_owned();
    (sample.payload().to_bytes().into_owned(), a)
}

/// A call on `key`: rclpy's CDR bytes of the request and an attachment in, the reply
/// decoded by rclpy, the same team as `muster allocate` computes; and a payload that is
/// no request gets the service's response with its error kind.
fn a_call_allocates_as_muster_allocate(ros: &Ros, session: &zenoh::Session, key: &str) {
    let dir = tempfile::tempdir().unwrap();
    let req = serde_json::json!({
        "q": [[10.4, 5.1, 19.2], [4.8, 20.5, 9.9], [20.3, 9.6, 5.4]], "available": [15, 15, 15],
        "y_star": [[120.0, 90.0, 150.0], [80.0, 160.0, 100.0], [150.0, 110.0, 70.0]],
        "weights": [[0.5, 0.2, 0.3], [0.2, 0.6, 0.2], [0.3, 0.3, 0.4]]});
    let req_path = dir.path().join("req.json");
    std::fs::write(&req_path, req.to_string()).unwrap();
    let payload = unhex(&cdr(ros, &["encode-allocate", req_path.to_str().unwrap()]));
    let mut att = Vec::new();
    att.extend_from_slice(&41i64.to_le_bytes());
    att.extend_from_slice(&1_700_000_000_000_000_000i64.to_le_bytes());
    att.push(16);
    let gid: [u8; 16] = std::array::from_fn(|i| i as u8 * 7);
    att.extend_from_slice(&gid);
    let (bytes, a) = rmw_call(session, key, &att, payload.clone());
    assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR little endian header");
    assert_eq!(a.len(), 33);
    assert_eq!(
        &a[..8],
        &41i64.to_le_bytes(),
        "the sequence number is echoed"
    );
    assert_eq!(
        (a[16], &a[17..]),
        (16, &gid[..]),
        "the client's GID is echoed"
    );
    let resp: Value = serde_json::from_str(&cdr(ros, &["decode-allocate", &hex(&bytes)])).unwrap();
    assert_eq!(resp["ok"], true, "{resp}");
    assert_eq!(resp["served_by"], "z1");
    let direct = Command::new(MUSTER)
        .args(["allocate", req_path.to_str().unwrap()])
        .output()
        .unwrap();
    let direct: Value = serde_json::from_slice(&direct.stdout).unwrap();
    assert_eq!(resp["x"], direct["x"], "{resp} / {direct}");

    // A payload that is no request gets the service's response with its error kind.
    let (bytes, _) = rmw_call(session, key, &att, vec![0, 1, 0, 0, 9]);
    let resp: Value = serde_json::from_str(&cdr(ros, &["decode-allocate", &hex(&bytes)])).unwrap();
    assert_eq!(
        (resp["ok"].as_bool(), resp["error_kind"].as_str()),
        (Some(false), Some("parse_error")),
        "{resp}"
    );
}

/// The model topic (`model_key`): a new version after demonstrations, submitted with a
/// muster client of `zargs`, in CDR with an attachment.
fn the_model_topic_carries_new_versions(
    ros: &Ros,
    session: &zenoh::Session,
    zargs: &muster_services::transport::net::ZenohConfig,
    fleet: &str,
    model_key: &str,
) {
    let sub = session.declare_subscriber(model_key).wait().unwrap();
    let client = muster_services::client::Client::open(zargs.config().unwrap(), fleet).unwrap();
    client.wait_for_learner(Duration::from_secs(20)).unwrap();
    let demos: Vec<muster::Demonstration> = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/data/tiny.jsonl"
    ))
    .unwrap()
    .lines()
    .map(|l| serde_json::from_str(l).unwrap())
    .collect();
    let ack = client
        .submit_demos(&demos, Some("zenoh-test"), Some(1), Duration::from_secs(10))
        .unwrap();
    let sample = sub
        .recv_timeout(Duration::from_secs(20))
        .unwrap()
        .expect("a model sample");
    assert_eq!(sample.attachment().map(|a| a.to_bytes().len()), Some(33));
    let model: Value = serde_json::from_str(&cdr(
        ros,
        &["decode-model", &hex(&sample.payload().to_bytes())],
    ))
    .unwrap();
    assert_eq!(model["version"].as_u64(), Some(ack.version), "{model}");
    assert_eq!(model["demonstrations"].as_u64(), Some(demos.len() as u64));
    assert_eq!(
        (model["tasks"].as_u64(), model["traits"].as_u64()),
        (Some(3), Some(3))
    );
}

#[test]
fn rmw_zenoh_peers_reach_the_node_natively_on_zenoh() {
    let Some(ros) = ros() else {
        return;
    };
    let fleet = format!("ros2z-{}", std::process::id());
    let free = || muster_services::transport::net::free_endpoint().unwrap();
    let (learner_at, alloc_at, node_at) = (free(), free(), free());
    let domain = 201 + std::process::id() % 30;
    let _fleet = start_zenoh_fleet(&fleet, domain, &learner_at, &alloc_at, &node_at);
    // A plain zenoh peer, as an rmw_zenoh node would be: keys built from rmw_zenoh's
    // documented layout with the hashes rosidl wrote (not muster's own computation).
    let zargs = muster_services::transport::net::ZenohConfig::loopback(
        vec![],
        vec![node_at.clone(), learner_at.clone()],
    );
    let session = zenoh::open(zargs.config().unwrap()).wait().unwrap();
    let h_alloc = rosidl_hash("srv/Allocate.json", "muster_interfaces/srv/Allocate");
    let h_model = rosidl_hash("msg/Model.json", "muster_interfaces/msg/Model");
    let key = format!("{domain}/muster/allocate/muster_interfaces::srv::dds_::Allocate_/{h_alloc}");
    let model_key = format!("{domain}/muster/model/muster_interfaces::msg::dds_::Model_/{h_model}");

    the_graph_shows_the_node(&session, domain, &h_alloc, &h_model);
    a_call_allocates_as_muster_allocate(&ros, &session, &key);
    the_model_topic_carries_new_versions(&ros, &session, &zargs, &fleet, &model_key);
}
