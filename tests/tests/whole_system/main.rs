//! The whole-system tests, one module per concern: the real margbus processes over real
//! iceoryx2 shared memory, each test on its own domain and scratch directory, so any two of
//! them run side by side.
//!
//! One test binary rather than one per file: every file linked the same processes' helpers
//! and the same generic code of iceoryx2, serde_json and std again, and twenty such
//! binaries took minutes to build per target (CI builds them for x86-64 and aarch64).
//! `cargo test --workspace --test whole_system pipeline::` runs one module.

mod bad_input;
mod bridge;
mod calibration;
mod deb;
mod demo_network;
mod deploy_configs;
mod faults;
mod flightlog;
mod hybrid;
mod iio;
mod in_flight;
mod iox2;
mod launcher_signals;
mod mavlink;
mod one_writer;
mod other_user;
mod pipeline;
mod plugins;
mod systemd_stop;
mod viz;
