pub mod bt;
pub mod exec;
pub mod metrics;
pub mod plugins;
