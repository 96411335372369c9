//! margbus-publisher: where MARG samples come from.
//!
//! * [`csv`]: recordings in the `../shared/data` layout (replay, offline evaluation).
//! * [`sim`]: the SPEC §10 simulator, with ground truth.
//! * [`iio`]: a real IMU and magnetometer through the Linux IIO buffered interface.
//! * [`source`]: the one shape of them all ([`source::SampleSource`]), which
//!   [`ingest`] paces and publishes.

pub mod calsim;
pub mod csv;
pub mod iio;
pub mod ingest;
pub mod sim;
pub mod source;

pub use csv::{read_recording, CsvError, Recording, Row};
