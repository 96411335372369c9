//! The filters through the benchmark harness: accuracy on the recordings (BROAD, x-io,
//! cross-validated and started in flight), the simulator's closed-loop checks, the peers'
//! conventions and the calibration session. One test binary, a module per file (one build
//! and link instead of six); `cargo test --workspace --release --test accuracy in_flight::`
//! runs one module.

mod calibration;
mod closed_loop;
mod cross_validated;
mod in_flight;
mod peers;
mod real_data;
