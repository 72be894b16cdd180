//! A local client over iceoryx2 shared memory: publish demonstrations, read weight
//! updates, request an allocation. Run the services as in `zenoh_client.rs`, then:
//!
//! ```sh
//! cargo run --release --example ipc_client
//! ```

use muster::message::allocation::AllocateRequest;
use muster_paper::sim::{Expert, Scenario};
use muster_services::transport::ipc::IpcClient;
use std::time::{Duration, Instant};

fn main() -> muster::Result<()> {
    let client = IpcClient::connect("demo")?;
    let t0 = Instant::now();
    while !client.has_allocator() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200)); // let the learner's subscriber connect
    let expert = Expert::paper(&Scenario::Unique)?;
    let demos: Vec<_> = expert
        .demonstrations(100, 3)
        .collect::<muster::Result<_>>()?;
    client.publish_demos(&demos)?;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(2) {
        if let Some(m) = client.latest_model()? {
            println!(
                "weight update: version {} from {} demonstrations",
                m.version, m.demonstrations
            );
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(4);
    let req = AllocateRequest::for_team(&expert.setup.draw_team(&mut rng), vec![15; 3]);
    let reply = client.allocate(&req, Duration::from_secs(5))?;
    println!(
        "allocation {:?}, objective {:.3}, model version {:?}",
        reply.x, reply.objective, reply.model_version
    );
    Ok(())
}
