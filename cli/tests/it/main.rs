//! The integration tests of the binaries, in one test binary so that zenoh, iceoryx2 and
//! the DDS stack are linked once (`cargo test -p muster-cli --test it`; a module or test
//! by name: `cargo test -p muster-cli --test it bus_ipc::`).
//!
//! * `cli_*` — each `muster` command through the real binary;
//! * `bus_*`, `deadline`, `durability` — the learner and allocator as separate processes
//!   over real iceoryx2 and zenoh, the secure profiles, nothing acknowledged lost;
//! * `compose` — the docker-compose stack (ignored unless asked for: `.ci/run` runs it
//!   where Docker is);
//! * `dashboard_browser` — the dashboard in a real Chromium;
//! * `ros2_rclpy` — `muster ros2` against a stock rclpy;
//! * `docs`, `code_size` — the documentation's links and commands, and the size rules.

mod bus_ipc;
mod bus_secure;
mod bus_zenoh;
mod cli_allocate;
mod cli_bench_bus;
mod cli_learn;
mod cli_router;
mod cli_simulate;
mod cli_suggest;
mod cli_up;
mod code_size;
mod common;
mod compose;
mod dashboard_browser;
mod deadline;
mod docs;
mod durability;
#[cfg(feature = "ros2")]
mod ros2_rclpy;
mod services;

/// Without the `ros2` feature of muster-cli the ROS 2 tests are not built: say so, and
/// fail under CI, which must run them (`cargo test --workspace --all-features`).
#[cfg(not(feature = "ros2"))]
#[test]
fn ros2_tests_need_the_ros2_feature() {
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must run the tests with --all-features (the ros2 feature of muster-cli)"
    );
    eprintln!("the ROS 2 tests are not built: cargo test --workspace --all-features builds them");
}
