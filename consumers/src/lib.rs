//! margbus-consumers: processes that use the attitude.
//!
//! * [`logger`]: the flight log (compressed MCAP, [`flightlog`]), CSV in the
//!   `../shared/data` layout on request, sequence gaps counted.
//! * [`controller`]: PD attitude hold with a declared staleness failsafe.
//! * [`foxglove`]: the payloads' forms in Foxglove: JSON live, the transform in the log.

pub mod calibrate;
pub mod compare;
pub mod controller;
pub mod flightlog;
pub mod foxglove;
pub mod logger;
