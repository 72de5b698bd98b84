//! The stable plugin ABI of moa-console.
//!
//! A plugin is a `cdylib` that exports one root module ([`PluginModRef`]): a
//! manifest and one constructor per plugin kind. Plugin authors implement the plain
//! traits of [`author`] ([`Robot`], [`Policy`], [`Checker`], [`Expert`]) and call
//! [`export_plugin!`]; the macro wraps every entry point so that a panic becomes a
//! [`PluginError`] of kind [`ErrorKind::Panicked`] instead of ending the console.
//!
//! Everything that crosses the boundary is a `StableAbi` type from [`types`]; the
//! host checks the version and the layout of the whole module when it loads it.

pub mod abi;
pub mod author;
pub mod claim;
pub mod controller;
pub mod diagnostics;
pub mod error;
pub mod inclusion;
pub mod rules;
#[cfg(feature = "testing")]
pub mod testing;
pub mod types;

pub use abi::{
    CheckerBox, ExpertBox, HostBox, HostServices, PluginMod, PluginModRef, PolicyBox, RobotBox,
};
pub use author::{Checker, Expert, Host, Policy, Robot};
pub use error::{ErrorKind, PluginError};
pub use types::*;

// Re-exported for the export macro and for plugin authors' own types.
pub use abi_stable;

/// The plugin-api version; the host refuses a plugin built against an
/// incompatible one (for 0.x versions, another minor version).
pub const API_VERSION: &str = env!("CARGO_PKG_VERSION");

/// docs/plugins.md, whose Rust blocks are compiled and run as this crate's doc
/// tests (with the `testing` feature, which `cargo test --workspace` turns on).
#[cfg(doctest)]
#[doc = include_str!("../../docs/plugins.md")]
pub struct PluginsGuide;
