//! margbus-consumers: processes that use the attitude.
//!
//! * [`logger`]: CSV in the `../shared/data` layout plus MCAP, sequence gaps counted.
//! * [`controller`]: PD attitude hold with a declared staleness failsafe.
//! * [`foxglove`]: the payloads' JSON forms in the MCAP file and the live view.

pub mod calibrate;
pub mod compare;
pub mod controller;
pub mod foxglove;
pub mod logger;
