//! The router topology of the secure profile (configs/zenoh/secure/router/): a router
//! with the shipped profile (what zenohd runs: a zenoh session in router mode, here in
//! the test process), the learner and the allocator as separate client processes, every
//! link mutual TLS with a password, access control on the router only. Authorised
//! identities work through it; sessions without the fleet's certificate or password open
//! none, and what authenticated identities may not send is dropped; with the router's
//! rules off, the same forged update takes the fleet over (the control).

use super::*;

/// The router topology: the router session (with `router_edits` applied to its shipped
/// profile), the learner and the allocator connected to it. Returns the router session,
/// its endpoint and the services.
fn routed_fleet(
    pki: &Pki,
    fleet: &str,
    router_edits: &[(&str, String)],
) -> (zenoh::Session, String, Service, Service) {
    let at = tls_endpoint();
    let mut rc = zenoh::Config::from_file(pki.profile("router-router")).unwrap();
    rc.insert_json5("listen/endpoints", &format!("[{at:?}]"))
        .unwrap();
    for (k, v) in router_edits {
        rc.insert_json5(k, v).unwrap();
    }
    let router = zenoh::open(rc).wait().unwrap();
    let learner = serve_with(pki, "learner", "router-learner", fleet, &["-e", &at]);
    let allocator = serve_with(pki, "allocator", "router-allocator", fleet, &["-e", &at]);
    (router, at, learner, allocator)
}

/// The authorised identities' sessions through the router, and the model they made.
struct Authorised {
    /// The producer, which submitted and published demonstrations.
    _producer: Client,
    /// The ROS 2 node's identity (`muster ros2`), which submitted demonstrations too.
    node: Client,
    /// The client, which read the model.
    client: Client,
    /// The model with all those demonstrations.
    model: Model,
}

/// Authorised: the producer submits and publishes, the ROS 2 node's identity submits,
/// and the client gets the model with all of it.
fn authorised_work(pki: &Pki, fleet: &str, via: &[String]) -> Authorised {
    let producer = Client::connect(&pki.args("router-producer", via), fleet).unwrap();
    producer.wait_for_learner(PATIENCE).unwrap();
    let ack = producer
        .submit_demos(&demos(40, 1), Some("p1"), Some(1), Duration::from_secs(20))
        .unwrap();
    assert_eq!((ack.accepted, ack.demonstrations), (40, 40), "{ack:?}");
    producer.publish_demos(&demos(10, 2)).unwrap();
    // The ROS 2 node's identity (`muster ros2`) submits too, and allocates below.
    let node = Client::connect(&pki.args("router-ros2", via), fleet).unwrap();
    node.wait_for_learner(PATIENCE).unwrap();
    let ack = node
        .submit_demos(&demos(5, 4), Some("ros2"), Some(1), Duration::from_secs(20))
        .unwrap();
    assert_eq!(ack.accepted, 5, "{ack:?}");
    let client = Client::connect(&pki.args("router-client", via), fleet).unwrap();
    let t0 = Instant::now();
    let model = loop {
        match client.model(Duration::from_secs(5)) {
            Ok(m) if m.demonstrations == 55 || t0.elapsed() > PATIENCE => break m,
            Err(e) if t0.elapsed() > PATIENCE => panic!("no model through the router: {e}"),
            _ => std::thread::sleep(Duration::from_millis(100)),
        }
    };
    assert_eq!(
        model.demonstrations, 55,
        "the published batch never arrived"
    );
    Authorised {
        _producer: producer,
        node,
        client,
        model,
    }
}

/// Sessions without the fleet's certificate or password open no session through the
/// router (while the client's own profile, failing fast, does).
fn strangers_are_refused(pki: &Pki, via: &[String]) {
    assert!(
        !open_fails(pki.config("router-client", via, &fail_fast())),
        "the client's own profile does not connect to the router"
    );
    let refused = [
        (
            "no client certificate",
            vec![("transport/link/tls/enable_mtls", "false".into())],
        ),
        (
            "a client certificate of another CA",
            pki.other_ca_identity("client"),
        ),
        (
            "a wrong password",
            vec![("transport/auth/usrpwd/password", "\"guess\"".into())],
        ),
        (
            "no user name and password",
            vec![
                ("transport/auth/usrpwd/user", "null".into()),
                ("transport/auth/usrpwd/password", "null".into()),
            ],
        ),
    ];
    for (what, edits) in refused {
        assert!(
            open_fails(pki.config("router-client", via, &fail_fast_with(edits))),
            "a session with {what} connected to the router"
        );
    }
}

/// Authenticated identities that may not: the client, the producer and the ROS 2 node
/// publish the forged update, the client publishes and submits demonstrations (and gets
/// no acknowledgement). The callers check that the router dropped all of it.
fn identities_send_what_they_may_not(
    pki: &Pki,
    via: &[String],
    fleet: &str,
    forged: &[u8],
    rogue_demos: &[u8],
) {
    for role in ["router-client", "router-producer", "router-ros2"] {
        let s = zenoh::open(pki.config(role, via, &[])).wait().unwrap();
        let key = |k: &str| format!("muster/{fleet}/{k}");
        for _ in 0..3 {
            s.put(key("weights"), forged.to_vec())
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .wait()
                .unwrap();
        }
        if role == "router-client" {
            assert!(
                !attempt_everything(&s, fleet, forged, rogue_demos),
                "the client's demonstrations were acknowledged"
            );
        }
        std::thread::sleep(Duration::from_millis(500));
        s.close().wait().unwrap();
    }
}

/// The stock Python client (eclipse-zenoh, JSON) with the client identity over TLS
/// through the router at `at`, where such a Python is found.
fn python_client_works(pki: &Pki, at: &str, fleet: &str) {
    let Some(python) = common::python_with_bus() else {
        return;
    };
    let out = Command::new(&python)
        .arg(Path::new(REPO).join("examples/python/client.py"))
        .arg("--config")
        .arg(pki.profile("router-client"))
        .args(["--connect", at, "--fleet", fleet, "--no-demos"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python client over TLS through the router: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn router_topology_admits_authorised_identities_and_refuses_the_rest() {
    let pki = Pki::new();
    let fleet = format!("routed-{}", std::process::id());
    let (_router, at, _learner, _allocator) = routed_fleet(&pki, &fleet, &[]);
    let via = std::slice::from_ref(&at);
    // Authorised: the producer submits and publishes, the client gets the model and
    // allocations made with it.
    let ok = authorised_work(&pki, &fleet, via);
    let (client, model) = (&ok.client, &ok.model);
    let req = team_request(7);
    allocate_at(client, &req, model.version);
    allocate_at(&ok.node, &req, model.version);
    let before = state(client, &req);

    // What the attack of the issue sent: the current model, far newer, as a weight
    // update; and valid demonstrations.
    let (forged, rogue_demos) = forgeries(model, 1_000_000);

    strangers_are_refused(&pki, via);
    // The dashboard's identity reads the fleet and may not write to it.
    dashboard_reads(
        &pki,
        "router-dashboard",
        via,
        &fleet,
        model.version,
        &forged,
        &rogue_demos,
    );

    // The router drops all that the identities may not send: no model version, no
    // demonstration count changes.
    identities_send_what_they_may_not(&pki, via, &fleet, &forged, &rogue_demos);
    assert_eq!(
        state(client, &req),
        before,
        "a forged update or demonstrations got through the router"
    );

    python_client_works(&pki, &at, &fleet);
}

/// The control of the test above: with the router's access control off, the same
/// forged update from the client identity takes the allocator over, as the issue found
/// on the plain stack. So the test above fails when the rules are loosened.
#[test]
fn without_the_routers_rules_a_client_takes_the_fleet_over() {
    let pki = Pki::new();
    let fleet = format!("loose-{}", std::process::id());
    let open = [("access_control/enabled", "false".to_string())];
    let (_router, at, _learner, _allocator) = routed_fleet(&pki, &fleet, &open);
    let via = std::slice::from_ref(&at);
    let producer = Client::connect(&pki.args("router-producer", via), &fleet).unwrap();
    producer.wait_for_learner(PATIENCE).unwrap();
    producer
        .submit_demos(&demos(40, 1), Some("p1"), Some(1), Duration::from_secs(20))
        .unwrap();
    let client = Client::connect(&pki.args("router-client", via), &fleet).unwrap();
    let model = client.model(Duration::from_secs(10)).unwrap();
    let req = team_request(7);
    allocate_at(&client, &req, model.version);
    let mut forged = model.clone();
    forged.version += 1_000_000;
    let forged = bus::encode(Kind::Model, &forged, Encoding::Json);
    let s = zenoh::open(pki.config("router-client", via, &[]))
        .wait()
        .unwrap();
    s.put(format!("muster/{fleet}/weights"), forged)
        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
        .wait()
        .unwrap();
    allocate_at(&client, &req, model.version + 1_000_000);
    s.close().wait().unwrap();
}
