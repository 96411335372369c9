//! margbus-consumers: processes that use the attitude.
//!
//! * [`logger`]: CSV in the `../shared/data` layout plus MCAP, sequence gaps counted.
//! * [`controller`]: PD attitude hold with a declared staleness failsafe.

pub mod calibrate;
pub mod compare;
pub mod controller;
pub mod logger;
