//! A remote client over zenoh: submit demonstrations, watch weight updates, request an
//! allocation.
//!
//! ```sh
//! target/release/muster-learner   --fleet demo -l tcp/127.0.0.1:7447 --no-multicast-scouting &
//! target/release/muster-allocator --fleet demo -e tcp/127.0.0.1:7447 -l tcp/127.0.0.1:7448 --no-multicast-scouting &
//! cargo run --release --example zenoh_client -- tcp/127.0.0.1:7447 tcp/127.0.0.1:7448
//! ```

use muster::message::allocation::AllocateRequest;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use std::time::Duration;

fn main() -> muster::Result<()> {
    let endpoints: Vec<String> = std::env::args().skip(1).collect();
    let client = Client::connect(&ZenohConfig::loopback(vec![], endpoints), "demo")?;
    let _watch = client.watch_weights(|m| {
        println!(
            "weight update: version {} from {} demonstrations",
            m.version, m.demonstrations
        )
    })?;
    let expert = Expert::paper(&Scenario::Unique)?;
    let demos: Vec<_> = expert
        .demonstrations(100, 1)
        .collect::<muster::Result<_>>()?;
    let ack = client.submit_demos(&demos, Some("example"), Some(1), Duration::from_secs(5))?;
    println!(
        "submitted: {} accepted, model version {}",
        ack.accepted, ack.version
    );
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(2);
    let req = AllocateRequest::for_team(&expert.setup.draw_team(&mut rng), vec![15; 3]);
    std::thread::sleep(Duration::from_millis(200)); // let the allocator apply the update
    let reply = client.allocate(&req, Duration::from_secs(5))?;
    println!(
        "allocation {:?}, objective {:.3}, model version {:?}",
        reply.x, reply.objective, reply.model_version
    );
    Ok(())
}
