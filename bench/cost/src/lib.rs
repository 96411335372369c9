//! Nothing but a home for `benches/filters.rs`, the criterion benchmark of the filters'
//! per-update cost (`cargo bench -p margbus-cost`): criterion is this package's
//! dev-dependency alone, so `cargo test --workspace` never builds it.
