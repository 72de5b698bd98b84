pub mod bt;
pub mod metrics;
