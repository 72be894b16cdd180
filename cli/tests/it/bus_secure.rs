//! The secure zenoh profile (configs/zenoh/secure/, docs/security.md) with real sessions:
//! a learner and an allocator as separate processes over mutual TLS, with user/password
//! authentication and zenoh access control. Authorised producers and clients work;
//! sessions without the right certificate or password cannot connect, and sessions
//! with a valid identity that is not allowed to publish weights or demonstrations
//! change nothing.
//!
//! Certificates are made at test time in a temporary directory, the fleet's by
//! `muster certs` (muster_services::certs) and another CA's by scripts/gen-certs.sh;
//! the shipped profiles are copied there with their relative paths made absolute (and
//! nothing else changed), and the endpoints are given on the command line.
//!
//! This module holds the PKI, the probes and the peer-to-peer topology (each service
//! listening on TLS); `router` the router topology (configs/zenoh/secure/router/).

use muster::demo::{Demonstration, DemonstrationDoc};
use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster::message::bus::{self, DemoBatch, Encoding, Kind};
use muster::model::Model;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

use crate::services as common;
use common::Service;

mod router;

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
/// Generous: CI machines may be slow and loaded.
const PATIENCE: Duration = Duration::from_secs(60);

/// Run scripts/gen-certs.sh into `dir`.
fn gen_certs(dir: &Path) {
    let out = Command::new("bash")
        .arg(Path::new(REPO).join("scripts/gen-certs.sh"))
        .arg("-o")
        .arg(dir)
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "gen-certs.sh failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A temporary PKI (the fleet's CA, and another CA) and copies of the shipped profiles.
struct Pki {
    dir: tempfile::TempDir,
}

impl Pki {
    fn new() -> Pki {
        let dir = tempfile::tempdir().unwrap();
        // The fleet's PKI by `muster certs` (rcgen), the foreign CA by the OpenSSL script:
        // both ways of making certificates are exercised.
        muster_services::certs::issue(&muster_services::certs::Plan::new(dir.path().join("certs")))
            .unwrap();
        gen_certs(&dir.path().join("other-ca"));
        let peer =
            ["learner", "allocator", "producer", "client", "dashboard"].map(|r| (r.to_string(), r));
        let routed = [
            "router",
            "learner",
            "allocator",
            "producer",
            "client",
            "dashboard",
            "ros2",
        ]
        .map(|r| (format!("router-{r}"), r));
        for (role, file) in peer.iter().chain(&routed) {
            let dir_of = if role.starts_with("router-") {
                "router/"
            } else {
                ""
            };
            let shipped =
                Path::new(REPO).join(format!("configs/zenoh/secure/{dir_of}{file}.json5"));
            let text = std::fs::read_to_string(&shipped).unwrap();
            // The profiles' paths are relative to the working directory (the repository
            // root): point them at the temporary certificates (with the passwords and the
            // dictionary made with them).
            let certs = format!("\"{}/", dir.path().join("certs").display());
            let configs = format!("\"{REPO}/configs/");
            assert!(text.contains("\"certs/"), "{role}: no certs/ path");
            let copy = text
                .replace("\"certs/", &certs)
                .replace("\"file:certs/", &certs.replacen('"', "\"file:", 1))
                .replace("\"configs/", &configs);
            std::fs::write(dir.path().join(format!("{role}.json5")), copy).unwrap();
        }
        Pki { dir }
    }

    /// The test copy of the shipped profile of `role`.
    fn profile(&self, role: &str) -> PathBuf {
        self.dir.path().join(format!("{role}.json5"))
    }

    fn cert(&self, ca: &str, file: &str) -> String {
        // JSON5 string values.
        format!(
            "{:?}",
            self.dir.path().join(ca).join(file).display().to_string()
        )
    }

    /// Edits that give a session the certificate and key of `identity` issued by the
    /// other CA.
    fn other_ca_identity(&self, identity: &str) -> Edits {
        vec![
            (
                "transport/link/tls/connect_certificate",
                self.cert("other-ca", &format!("{identity}.pem")),
            ),
            (
                "transport/link/tls/connect_private_key",
                self.cert("other-ca", &format!("{identity}.key")),
            ),
        ]
    }

    /// Options for a muster client with the profile of `role`, connecting to `connect`.
    fn args(&self, role: &str, connect: &[String]) -> ZenohConfig {
        let mut z = ZenohConfig::loopback(vec![], connect.to_vec());
        z.config = Some(self.profile(role));
        if role.starts_with("router-") {
            z.mode = None; // the profile's: a client of the router
        }
        z
    }

    /// A zenoh configuration: the profile of `role`, connecting to `connect`, with
    /// `edits` (zenoh config path, JSON5 value) applied.
    fn config(&self, role: &str, connect: &[String], edits: &[(&str, String)]) -> zenoh::Config {
        let mut c = self.args(role, connect).config().unwrap();
        for (k, v) in edits {
            c.insert_json5(k, v)
                .unwrap_or_else(|e| panic!("{k} = {v}: {e}"));
        }
        c
    }
}

/// Edits of a zenoh configuration: (config path, JSON5 value).
type Edits = Vec<(&'static str, String)>;

/// A loopback TLS endpoint on a free port.
fn tls_endpoint() -> String {
    common::endpoint().replacen("tcp/", "tls/", 1)
}

/// `muster-<role>` with the test copy of its secure profile; zenoh only (the
/// iceoryx2 side is outside zenoh's access control, see docs/security.md).
fn serve(pki: &Pki, role: &str, fleet: &str, args: &[&str]) -> Service {
    serve_with(pki, role, role, fleet, args)
}

/// `muster-<role>` with the test copy of the profile `profile`.
fn serve_with(pki: &Pki, role: &str, profile: &str, fleet: &str, args: &[&str]) -> Service {
    let child = Command::new(common::binary(role))
        .args(["--fleet", fleet, "--no-ipc", "-c"])
        .arg(pki.profile(profile))
        .args(args)
        .env("MUSTER_LOG", "error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    Service(child)
}

fn demos(n: usize, seed: u64) -> Vec<Demonstration> {
    Expert::paper(&Scenario::Unique)
        .unwrap()
        .demonstrations(n, seed)
        .collect::<Result<_, _>>()
        .unwrap()
}

fn team_request(seed: u64) -> AllocateRequest {
    let expert = Expert::paper(&Scenario::Unique).unwrap();
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    let q = expert.setup.draw_team(&mut rng);
    AllocateRequest::for_team(&q, expert.setup.available.clone())
}

/// Allocate until the reply uses at least `version` (weight updates reach the
/// allocator asynchronously).
fn allocate_at(c: &Client, req: &AllocateRequest, version: u64) -> AllocateReply {
    let t0 = Instant::now();
    loop {
        let r = c.allocate(req, Duration::from_secs(5));
        match &r {
            Ok(r) if r.model_version >= Some(version) => return r.clone(),
            _ if t0.elapsed() < PATIENCE => std::thread::sleep(Duration::from_millis(100)),
            _ => panic!("the allocator never served version {version}: {r:?}"),
        }
    }
}

/// The learner's (demonstrations, version) and the allocator's model version, as the
/// authorised client sees them.
fn state(c: &Client, req: &AllocateRequest) -> (u64, u64, Option<u64>) {
    let m = c.model(Duration::from_secs(10)).unwrap();
    let a = c.allocate(req, Duration::from_secs(10)).unwrap();
    (m.demonstrations, m.version, a.model_version)
}

/// Whether `zenoh::open` with `config` fails.
fn open_fails(config: zenoh::Config) -> bool {
    match zenoh::open(config).wait() {
        Ok(s) => {
            let _ = s.close().wait();
            false
        }
        Err(_) => true,
    }
}

/// A demonstration batch as JSON, for raw zenoh sessions (no producer id, so that
/// the learner would apply every copy it got).
fn batch_json(d: &[Demonstration]) -> Vec<u8> {
    let b = DemoBatch {
        protocol: Some(bus::PROTOCOL_VERSION),
        producer: None,
        seq: None,
        demos: d.iter().cloned().map(DemonstrationDoc::from).collect(),
    };
    bus::encode(Kind::Demos, &b, Encoding::Json)
}

/// With a raw session (no access control of its own), try everything a producer or
/// the learner may do: publish a weight update (valid, newer than the allocator's
/// model, so it would be applied), publish and submit valid demonstrations. Returns
/// whether any submission was acknowledged.
fn attempt_everything(s: &zenoh::Session, fleet: &str, forged: &[u8], d: &[u8]) -> bool {
    let key = |k: &str| format!("muster/{fleet}/{k}");
    let json = zenoh::bytes::Encoding::APPLICATION_JSON;
    for _ in 0..3 {
        s.put(key("weights"), forged.to_vec())
            .encoding(json.clone())
            .wait()
            .unwrap();
        s.put(key("demos"), d.to_vec())
            .encoding(json.clone())
            .wait()
            .unwrap();
    }
    let replies = s
        .get(key("demos/submit"))
        .payload(d.to_vec())
        .encoding(json)
        .timeout(Duration::from_secs(3))
        .wait()
        .unwrap();
    let mut acked = false;
    while let Ok(r) = replies.recv() {
        acked |= r.result().is_ok();
    }
    acked
}

/// The dashboard's identity (`role`: its profile) reads what `muster dashboard` needs:
/// the status reports of both services, the model (of `version`), the liveliness tokens;
/// and what it tries to write (a weight update, demonstrations, a submission) changes
/// nothing: no acknowledgement here, and the callers check the fleet's state after.
fn dashboard_reads(
    pki: &Pki,
    role: &str,
    via: &[String],
    fleet: &str,
    version: u64,
    forged: &[u8],
    rogue_demos: &[u8],
) {
    let dash = zenoh::open(pki.config(role, via, &[])).wait().unwrap();
    let reports = dash
        .declare_subscriber(format!("muster/{fleet}/status/*/*"))
        .wait()
        .unwrap();
    let mut roles = std::collections::BTreeSet::new();
    let t0 = Instant::now();
    while roles.len() < 2 {
        assert!(
            t0.elapsed() < PATIENCE,
            "{role}: status reports seen: {roles:?}"
        );
        if let Ok(Some(s)) = reports.recv_timeout(Duration::from_millis(200)) {
            let st = muster::message::status::Status::from_json(&s.payload().to_bytes()).unwrap();
            roles.insert(st.role);
        }
    }
    let replies = dash
        .get(format!("muster/{fleet}/model"))
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap();
    let got = replies.recv().unwrap().into_result().unwrap();
    let seen: Model = serde_json::from_slice(&got.payload().to_bytes()).unwrap();
    assert_eq!(seen.version, version, "{role}");
    let tokens = dash
        .liveliness()
        .get(format!("muster/{fleet}/alive/*/*"))
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap();
    assert_eq!(
        std::iter::from_fn(|| tokens.recv().ok()).count(),
        2,
        "{role}"
    );
    assert!(
        !attempt_everything(&dash, fleet, forged, rogue_demos),
        "{role}: the dashboard's demonstrations were acknowledged"
    );
    dash.close().wait().unwrap();
}

/// Edits that make a session fail fast instead of retrying in the background.
fn fail_fast() -> Edits {
    vec![
        ("connect/timeout_ms", "0".to_string()),
        ("connect/exit_on_failure", "true".to_string()),
    ]
}

/// [`fail_fast`] and then `extra`.
fn fail_fast_with(extra: Edits) -> Edits {
    let mut e = fail_fast();
    e.extend(extra);
    e
}

/// What an attacker sends: the current `model` made `newer` versions newer (by a
/// "rogue" learner) as a weight update, and valid demonstrations, both as JSON.
fn forgeries(model: &Model, newer: u64) -> (Vec<u8>, Vec<u8>) {
    let mut forged = model.clone();
    forged.version += newer;
    forged.learner = Some("rogue".into());
    let forged = bus::encode(Kind::Model, &forged, Encoding::Json);
    (forged, batch_json(&demos(30, 3)))
}

/// The peer-to-peer fleet of the secure profile: the PKI, the fleet's name and the
/// endpoints the learner and the allocator listen on.
struct Peers {
    pki: Pki,
    fleet: String,
    learner_at: String,
    /// The learner's endpoint, then the allocator's.
    both: Vec<String>,
}

/// A session of the client identity subscribed to weight updates, counting what it
/// hears (the subscriber is undeclared before the session closes).
struct Spy {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _session: zenoh::Session,
    heard: Arc<AtomicUsize>,
}

impl Peers {
    /// A new PKI, and the learner and the allocator serving with their profiles
    /// (returned in that order: the caller decides when they stop).
    fn start() -> (Peers, Service, Service) {
        let pki = Pki::new();
        let fleet = format!("secure-{}", std::process::id());
        let learner_at = tls_endpoint();
        let allocator_at = tls_endpoint();
        let learner = serve(&pki, "learner", &fleet, &["-l", &learner_at]);
        let allocator = serve(
            &pki,
            "allocator",
            &fleet,
            &["-l", &allocator_at, "-e", &learner_at],
        );
        let both = vec![learner_at.clone(), allocator_at.clone()];
        let peers = Peers {
            pki,
            fleet,
            learner_at,
            both,
        };
        (peers, learner, allocator)
    }

    /// The learner's endpoint alone.
    fn learner_only(&self) -> &[String] {
        std::slice::from_ref(&self.learner_at)
    }

    /// Authorised: a producer submits demonstrations and gets acknowledgements (and
    /// publishes on the best-effort path), and a client gets the model with all of them.
    /// Returns the producer, the client and that model.
    fn authorised_work(&self) -> (Client, Client, Model) {
        let producer =
            Client::connect(&self.pki.args("producer", self.learner_only()), &self.fleet).unwrap();
        producer.wait_for_learner(PATIENCE).unwrap();
        let ack = producer
            .submit_demos(&demos(40, 1), Some("p1"), Some(1), Duration::from_secs(20))
            .unwrap();
        assert_eq!((ack.accepted, ack.demonstrations), (40, 40), "{ack:?}");
        // The best-effort path is allowed too.
        producer.publish_demos(&demos(10, 2)).unwrap();
        // ... and a client gets the model and allocations made with it.
        let client = Client::connect(&self.pki.args("client", &self.both), &self.fleet).unwrap();
        let t0 = Instant::now();
        let model = loop {
            let m = client.model(Duration::from_secs(5));
            match m {
                Ok(m) if m.demonstrations == 50 || t0.elapsed() > PATIENCE => break m,
                Err(e) if t0.elapsed() > PATIENCE => panic!("no model: {e}"),
                _ => {}
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        assert_eq!(
            model.demonstrations, 50,
            "the published batch never arrived"
        );
        assert!(model.version > ack.version);
        (producer, client, model)
    }

    /// (a) Sessions without a certificate of the fleet's CA cannot connect, nor (c) with
    /// the right certificate and the wrong password or none, nor over plain TCP; such a
    /// session left to retry in the background opens but reaches nobody.
    fn strangers_cannot_connect(&self, forged: &[u8], rogue_demos: &[u8]) {
        let pki = &self.pki;
        let tcp = [self.learner_at.replacen("tls/", "tcp/", 1)];
        // (what, endpoints, the edits after the fail-fast ones)
        let refused: Vec<(&str, &[String], Edits)> = vec![
            (
                "no client certificate",
                self.both.as_slice(),
                vec![("transport/link/tls/enable_mtls", "false".to_string())],
            ),
            (
                "a client certificate of another CA",
                self.both.as_slice(),
                pki.other_ca_identity("client"),
            ),
            (
                "another CA's certificate named learner",
                self.learner_only(),
                pki.other_ca_identity("learner"),
            ),
            (
                "trusting another CA only",
                self.both.as_slice(),
                [
                    vec![(
                        "transport/link/tls/root_ca_certificate",
                        pki.cert("other-ca", "ca.pem"),
                    )],
                    pki.other_ca_identity("client"),
                ]
                .concat(),
            ),
            (
                // (c) the right certificate, the wrong password or none
                "a wrong password",
                self.both.as_slice(),
                vec![("transport/auth/usrpwd/password", "\"guess\"".to_string())],
            ),
            (
                "no user name and password",
                self.both.as_slice(),
                vec![
                    ("transport/auth/usrpwd/user", "null".to_string()),
                    ("transport/auth/usrpwd/password", "null".to_string()),
                ],
            ),
            (
                "plain TCP to the TLS port",
                &tcp[..],
                vec![
                    ("transport/link/protocols", "[\"tcp\"]".to_string()),
                    ("access_control/enabled", "false".to_string()),
                ],
            ),
        ];
        // Control: the fail-fast edits alone do not stop the client's session.
        assert!(
            !open_fails(pki.config("client", &self.both, &fail_fast())),
            "the client's own profile does not connect"
        );
        for (what, connect, edits) in refused {
            let config = pki.config("client", connect, &fail_fast_with(edits));
            assert!(open_fails(config), "a session with {what} connected");
        }
        // Such a session, left to retry in the background, opens but reaches nobody.
        let lone = zenoh::open(pki.config(
            "client",
            &self.both,
            &[
                ("transport/link/tls/enable_mtls", "false".to_string()),
                ("connect/exit_on_failure", "false".to_string()),
                ("connect/timeout_ms", "-1".to_string()),
                ("access_control/enabled", "false".to_string()),
            ],
        ))
        .wait()
        .unwrap();
        assert!(!attempt_everything(&lone, &self.fleet, forged, rogue_demos));
        lone.close().wait().unwrap();
    }

    /// (b) Sessions that authenticate (a certificate of the CA, a password of the
    /// dictionary) but are not allowed: they connect, and their weight updates and
    /// demonstrations are dropped by the services' access control. They run without
    /// access control of their own (an attacker's configuration), connected to both.
    fn unauthorised_identities_are_dropped(&self, forged: &[u8], rogue_demos: &[u8]) {
        let pki = &self.pki;
        let no_acl = || vec![("access_control/enabled", "false".to_string())];
        // The producer's generated password, read from its file as a thief would.
        let stolen = muster_services::credentials::read_password(
            &pki.dir.path().join("certs/producer.password"),
        )
        .unwrap();
        let producer_password = vec![
            ("transport/auth/usrpwd/user", "\"producer\"".to_string()),
            ("transport/auth/usrpwd/password", format!("{stolen:?}")),
        ];
        // In client mode, a session goes through the node it connects to, which routes
        // for it: the learner must not pass anything on to the allocator.
        let via_learner = || {
            let mut e = no_acl();
            e.push(("mode", "\"client\"".to_string()));
            e
        };
        let learner_only = self.learner_only();
        let unauthorised = vec![
            ("the client", pki.config("client", &self.both, &no_acl())),
            (
                "the client in client mode, through the learner",
                pki.config("client", learner_only, &via_learner()),
            ),
            (
                "the client's certificate with the producer's password",
                pki.config(
                    "client",
                    &self.both,
                    &[no_acl(), producer_password].concat(),
                ),
            ),
        ];
        for (who, config) in unauthorised {
            let s = zenoh::open(config)
                .wait()
                .unwrap_or_else(|e| panic!("{who} could not connect: {e}"));
            assert!(
                !attempt_everything(&s, &self.fleet, forged, rogue_demos),
                "{who}: a submission was acknowledged"
            );
            s.close().wait().unwrap();
        }
        // A producer may send demonstrations, but not weight updates, directly or through
        // the learner.
        for config in [
            pki.config("producer", &self.both, &no_acl()),
            pki.config("producer", learner_only, &via_learner()),
        ] {
            let s = zenoh::open(config).wait().unwrap();
            for _ in 0..3 {
                s.put(format!("muster/{}/weights", self.fleet), forged.to_vec())
                    .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                    .wait()
                    .unwrap();
            }
            s.close().wait().unwrap();
        }
    }

    /// Clients may not watch weight updates either: a client-identity session (without
    /// access control of its own) that subscribes to them.
    fn spy_on_weights(&self) -> Spy {
        let no_acl = [("access_control/enabled", "false".to_string())];
        let session = zenoh::open(self.pki.config("client", &self.both, &no_acl))
            .wait()
            .unwrap();
        let heard = Arc::new(AtomicUsize::new(0));
        let subscriber = {
            let heard = heard.clone();
            session
                .declare_subscriber(format!("muster/{}/weights", self.fleet))
                .callback(move |_| {
                    heard.fetch_add(1, Ordering::Relaxed);
                })
                .wait()
                .unwrap()
        };
        Spy {
            _subscriber: subscriber,
            _session: session,
            heard,
        }
    }
}

/// Still working for the authorised: one more batch, and the allocator serves exactly
/// that version (a forged update, had it been applied, would stay ahead); `spy` heard
/// nothing of that update.
fn one_more_batch_reaches_the_allocator_only(
    producer: &Client,
    client: &Client,
    req: &AllocateRequest,
    before: (u64, u64, Option<u64>),
    spy: &Spy,
) {
    let ack = producer
        .submit_demos(&demos(5, 4), Some("p1"), Some(2), Duration::from_secs(20))
        .unwrap();
    assert_eq!(
        (ack.demonstrations, ack.version),
        (before.0 + 5, before.1 + 1)
    );
    let reply = allocate_at(client, req, ack.version);
    assert_eq!(reply.model_version, Some(ack.version));
    // The update reached the allocator; give a stray copy to the spy time to arrive.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) && spy.heard.load(Ordering::Relaxed) == 0 {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(
        spy.heard.load(Ordering::Relaxed),
        0,
        "a client heard weight updates"
    );
}

#[test]
fn secure_profile_admits_authorised_identities_and_refuses_the_rest() {
    let (peers, learner, allocator) = Peers::start();
    let (producer, client, model) = peers.authorised_work();
    let req = team_request(7);
    let reply = allocate_at(&client, &req, model.version);
    assert_eq!(reply.model_version, Some(model.version));
    let before = state(&client, &req);

    // A forged weight update the allocator would apply (valid, much newer), and valid
    // demonstrations the learner would apply.
    let (forged, rogue_demos) = forgeries(&model, 1000);

    // The dashboard's identity, connected to both services, reads the fleet and may not
    // write to it: nothing it sent changed the fleet.
    dashboard_reads(
        &peers.pki,
        "dashboard",
        &peers.both,
        &peers.fleet,
        model.version,
        &forged,
        &rogue_demos,
    );
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        state(&client, &req),
        before,
        "the dashboard's identity changed the fleet"
    );

    peers.strangers_cannot_connect(&forged, &rogue_demos);
    peers.unauthorised_identities_are_dropped(&forged, &rogue_demos);

    // Nothing changed: not the learner's demonstrations or version, not the allocator's
    // model (the forged update is 1000 versions newer). Watched for a while, since
    // dropped messages leave no trace.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) {
        assert_eq!(state(&client, &req), before, "state changed");
        std::thread::sleep(Duration::from_millis(200));
    }

    let spy = peers.spy_on_weights();
    one_more_batch_reaches_the_allocator_only(&producer, &client, &req, before, &spy);
    // Stop the services first: zenoh logs an error when a session undeclares a
    // subscriber whose declaration it refused (the spy's, when it closes).
    drop((allocator, learner));
}

#[test]
fn gen_certs_keeps_the_ca_and_issues_more_identities() {
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    gen_certs(&certs);
    let read = |f: &str| std::fs::read(certs.join(f)).unwrap();
    for id in ["ca", "learner", "allocator", "producer", "client", "router"] {
        assert!(read(&format!("{id}.pem")).starts_with(b"-----BEGIN CERTIFICATE-----"));
        // PKCS#8, which zenoh's TLS reads.
        assert!(read(&format!("{id}.key")).starts_with(b"-----BEGIN PRIVATE KEY-----"));
    }
    let (ca, learner) = (read("ca.pem"), read("learner.pem"));
    let script = Path::new(REPO).join("scripts/gen-certs.sh");
    let run = |args: &[&str]| {
        let out = Command::new("bash")
            .arg(&script)
            .arg("-o")
            .arg(&certs)
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    // Again: nothing replaced. With -i: one more identity from the same CA.
    run(&[
        "-i",
        "producer-2",
        "-s",
        "192.0.2.7",
        "-s",
        "fleet.example.org",
    ]);
    assert_eq!((read("ca.pem"), read("learner.pem")), (ca.clone(), learner));
    let verify = Command::new("openssl")
        .args(["verify", "-purpose", "sslclient", "-CAfile"])
        .arg(certs.join("ca.pem"))
        .arg(certs.join("producer-2.pem"))
        .output()
        .unwrap();
    assert!(verify.status.success());
    let text = Command::new("openssl")
        .args([
            "x509",
            "-noout",
            "-subject",
            "-ext",
            "subjectAltName",
            "-in",
        ])
        .arg(certs.join("producer-2.pem"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    for want in [
        "CN = producer-2",
        "IP Address:192.0.2.7",
        "DNS:fleet.example.org",
    ] {
        assert!(text.contains(want), "{want} not in {text}");
    }
    // --force: a new CA.
    run(&["--force"]);
    assert_ne!(read("ca.pem"), ca);
    // Bad input is refused.
    let bad = Command::new("bash")
        .arg(&script)
        .arg("-o")
        .arg(&certs)
        .args(["-i", "no/slash"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}
