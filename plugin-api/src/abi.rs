//! The boundary itself: one `#[sabi_trait]` per kind, the host's services, and the
//! root module every plugin library exports. Plugin authors do not implement these
//! traits by hand; [`crate::export_plugin!`] does it for them around the plain
//! traits of [`crate::author`], with the panic guard.

// The sabi_trait expansion puts trait impls inside consts.
#![allow(non_local_definitions)]

use crate::error::PluginError;
use crate::types::*;
use abi_stable::library::RootModule;
use abi_stable::sabi_trait;
use abi_stable::sabi_types::VersionStrings;
use abi_stable::std_types::{RArc, RBox, RResult, RStr, RString, RVec};
use abi_stable::{declare_root_module_statics, package_version_strings, StableAbi};

#[sabi_trait]
pub trait RobotDriverFfi: Send {
    fn info(&self) -> RResult<RobotInfo, PluginError>;
    fn observe(&mut self) -> RResult<Observation, PluginError>;
    /// One row of joint targets; a simulator advances one control period.
    fn command(&mut self, targets: RVec<f64>) -> RResult<(), PluginError>;
    /// Bring the robot to rest (hold position, grippers as they are).
    #[sabi(last_prefix_field)]
    fn safe_stop(&mut self) -> RResult<(), PluginError>;
}

#[sabi_trait]
pub trait PolicyBackendFfi: Send {
    /// Whether this instance can run the action ID: asked for every action node
    /// before the run, so a tree is refused before the robot moves.
    fn supports(&self, action_id: RStr<'_>) -> RResult<(), PluginError>;
    fn start(&mut self, request: ActionRequest) -> RResult<(), PluginError>;
    fn step(&mut self, request: &StepRequest) -> RResult<ActionChunk, PluginError>;
    #[sabi(last_prefix_field)]
    fn stop(&mut self) -> RResult<(), PluginError>;
}

#[sabi_trait]
pub trait ConditionCheckerFfi: Send {
    /// Whether this instance can judge the predicate ID (asked before the run).
    fn supports(&self, predicate_id: RStr<'_>) -> RResult<(), PluginError>;
    #[sabi(last_prefix_field)]
    fn check(&mut self, request: CheckRequest) -> RResult<CheckReply, PluginError>;
}

#[sabi_trait]
pub trait ExpertAgentFfi: Send {
    #[sabi(last_prefix_field)]
    fn answer(&mut self, request: ExpertRequest) -> RResult<ExpertReply, PluginError>;
}

/// What the console offers every plugin.
#[sabi_trait]
pub trait HostServices: Send + Sync + Clone {
    fn log(&self, level: LogLevel, message: RStr<'_>);
    /// A plugin-defined event for the session's event stream (`payload_json` is JSON).
    fn emit(&self, kind: RStr<'_>, payload_json: RStr<'_>);
    /// A completion from the console's configured models (`[models.NAME]`).
    /// `request_json`: `{"messages": [{"role": "system"|"user"|"assistant", "content":
    /// "..."} or {"role", "parts": [{"type": "text", "text"} | {"type": "image", "mime":
    /// "image/png", "base64"}]}], "temperature"?: f, "max_tokens"?: n, "json_schema"?:
    /// {...}}`; the reply: `{"text": "...",
    /// "model": "...", "prompt_tokens"?: n, "completion_tokens"?: n, "latency_ms": f}`.
    /// `NotConfigured` when the session has no models.
    #[sabi(last_prefix_field)]
    fn llm(&self, model: RStr<'_>, request_json: RStr<'_>) -> RResult<RString, PluginError>;
}

pub type RobotBox = RobotDriverFfi_TO<'static, RBox<()>>;
pub type PolicyBox = PolicyBackendFfi_TO<'static, RBox<()>>;
pub type CheckerBox = ConditionCheckerFfi_TO<'static, RBox<()>>;
pub type ExpertBox = ExpertAgentFfi_TO<'static, RBox<()>>;
pub type HostBox = HostServices_TO<'static, RArc<()>>;

/// The root module of a plugin library. A kind the library does not provide
/// answers its constructor with `ErrorKind::NotProvided`.
#[repr(C)]
#[derive(StableAbi)]
#[sabi(kind(Prefix(prefix_ref = PluginModRef)))]
#[sabi(missing_field(panic))]
pub struct PluginMod {
    pub manifest: extern "C" fn() -> RResult<Manifest, PluginError>,
    pub new_robot: extern "C" fn(Setup, HostBox) -> RResult<RobotBox, PluginError>,
    pub new_policy: extern "C" fn(Setup, HostBox) -> RResult<PolicyBox, PluginError>,
    pub new_checker: extern "C" fn(Setup, HostBox) -> RResult<CheckerBox, PluginError>,
    #[sabi(last_prefix_field)]
    pub new_expert: extern "C" fn(Setup, HostBox) -> RResult<ExpertBox, PluginError>,
}

impl RootModule for PluginModRef {
    declare_root_module_statics! {PluginModRef}
    const BASE_NAME: &'static str = "moa_plugin";
    const NAME: &'static str = "moa_plugin";
    const VERSION_STRINGS: VersionStrings = package_version_strings!();
}
