//! margbus-publisher: where MARG samples come from.
//!
//! * [`csv`]: recordings in the `../shared/data` layout (replay, offline evaluation).
//! * [`sim`]: the SPEC §10 simulator, with ground truth.
//! * [`iio`]: a real IMU and magnetometer through the Linux IIO buffered interface.

pub mod calsim;
pub mod csv;
pub mod iio;
pub mod ingest;
pub mod sim;

pub use csv::{read_recording, CsvError, Recording, Row};
