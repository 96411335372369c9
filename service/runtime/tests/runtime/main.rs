//! The runtime's tests through its public API, one module per part, in one test binary
//! (each binary links the runtime and iceoryx2 again). Signal handling has its own binary,
//! `termination.rs`: the handlers it installs are process-wide.

mod child;
mod cli_config;
mod error;
mod flightlog;
mod stats;
mod summary;
mod wait;
