//! The plugin author's side: plain Rust traits, a friendly handle on the host, and
//! the guard that turns a panic into [`ErrorKind::Panicked`].

use crate::abi::{
    CheckerBox, ConditionCheckerFfi, ConditionCheckerFfi_TO, ExpertAgentFfi, ExpertAgentFfi_TO,
    ExpertBox, HostBox, PolicyBackendFfi, PolicyBackendFfi_TO, PolicyBox, RobotBox, RobotDriverFfi,
    RobotDriverFfi_TO,
};
use crate::error::{ErrorKind, PluginError};
use crate::types::*;
use abi_stable::sabi_trait::TD_Opaque;
use abi_stable::std_types::{RErr, RResult, RStr, RVec};
use std::cell::{Cell, RefCell};
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;

/// A robot (or simulator): describes itself, observes, takes joint targets.
pub trait Robot: Send + 'static {
    fn info(&self) -> Result<RobotInfo, PluginError>;
    fn observe(&mut self) -> Result<Observation, PluginError>;
    /// One row of joint targets, in the order of `info().joint_names`.
    fn command(&mut self, targets: &[f64]) -> Result<(), PluginError>;
    fn safe_stop(&mut self) -> Result<(), PluginError>;
}

/// A learned (or scripted) policy that drives one action node at a time.
pub trait Policy: Send + 'static {
    /// Whether this instance can run `action_id`; the console asks for every
    /// action node bound to it before the run and refuses the tree on an error
    /// (say why: "no skill for 'AddCrushedIce'"). The default runs anything.
    fn supports(&self, action_id: &str) -> Result<(), PluginError> {
        let _ = action_id;
        Ok(())
    }
    fn start(&mut self, request: &ActionRequest) -> Result<(), PluginError>;
    /// The next chunk of joint targets for this observation (see [`StepRequest`]
    /// for what row 0 means and when the host asks).
    fn step(&mut self, request: &StepRequest) -> Result<ActionChunk, PluginError>;
    fn stop(&mut self) -> Result<(), PluginError>;
}

/// Judges a condition node from the observations before and after the last action.
pub trait Checker: Send + 'static {
    /// Whether this instance can judge `predicate_id` (asked before the run).
    /// The default judges anything.
    fn supports(&self, predicate_id: &str) -> Result<(), PluginError> {
        let _ = predicate_id;
        Ok(())
    }
    fn check(&mut self, request: &CheckRequest) -> Result<CheckReply, PluginError>;
}

/// Answers the clarification questions its prerequisites entail.
pub trait Expert: Send + 'static {
    fn answer(&mut self, request: &ExpertRequest) -> Result<ExpertReply, PluginError>;
}

/// The console's services, as a plugin sees them.
#[derive(Clone)]
pub struct Host(HostBox);

impl Host {
    pub fn new(inner: HostBox) -> Self {
        Host(inner)
    }

    pub fn log(&self, level: LogLevel, message: &str) {
        self.0.log(level, RStr::from_str(message));
    }

    pub fn info(&self, message: &str) {
        self.log(LogLevel::Info, message);
    }

    pub fn warn(&self, message: &str) {
        self.log(LogLevel::Warn, message);
    }

    /// A plugin event for the session's event stream; `payload_json` must be JSON.
    pub fn emit(&self, kind: &str, payload_json: &str) {
        self.0
            .emit(RStr::from_str(kind), RStr::from_str(payload_json));
    }

    /// A chat completion through the console's configured models (see
    /// `HostServices::llm` for the JSON forms).
    pub fn llm(&self, model: &str, request_json: &str) -> Result<String, PluginError> {
        self.0
            .llm(RStr::from_str(model), RStr::from_str(request_json))
            .into_result()
            .map(String::from)
    }
}

thread_local! {
    static IN_GUARD: Cell<bool> = const { Cell::new(false) };
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Inside a guard, a panic is recorded (message and location) instead of printed:
/// the console shows it as an error, and stderr may be the operator's terminal.
fn install_panic_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            if IN_GUARD.with(Cell::get) {
                let message = info
                    .payload()
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(a non-text panic payload)".into());
                let text = match info.location() {
                    Some(l) => format!("{message} (at {}:{})", l.file(), l.line()),
                    None => message,
                };
                LAST_PANIC.with(|p| *p.borrow_mut() = Some(text));
            } else {
                previous(info);
            }
        }));
    });
}

/// Runs `f`, turning a panic into `ErrorKind::Panicked` with its message.
/// Every entry point of a plugin goes through this.
pub fn guard<R>(f: impl FnOnce() -> Result<R, PluginError>) -> RResult<R, PluginError> {
    install_panic_hook();
    let outer = IN_GUARD.with(|g| g.replace(true));
    let result = panic::catch_unwind(AssertUnwindSafe(f));
    IN_GUARD.with(|g| g.set(outer));
    match result {
        Ok(r) => r.into(),
        Err(_) => {
            let message = LAST_PANIC
                .with(|p| p.borrow_mut().take())
                .unwrap_or_else(|| "panicked".into());
            RErr(PluginError::new(ErrorKind::Panicked, message))
        }
    }
}

/// Adapts an author's type to the ABI traits, every call guarded.
pub struct Guarded<T>(pub T);

impl<T: Robot> RobotDriverFfi for Guarded<T> {
    fn info(&self) -> RResult<RobotInfo, PluginError> {
        guard(|| self.0.info())
    }
    fn observe(&mut self) -> RResult<Observation, PluginError> {
        guard(|| self.0.observe())
    }
    fn command(&mut self, targets: RVec<f64>) -> RResult<(), PluginError> {
        guard(|| self.0.command(&targets))
    }
    fn safe_stop(&mut self) -> RResult<(), PluginError> {
        guard(|| self.0.safe_stop())
    }
}

impl<T: Policy> PolicyBackendFfi for Guarded<T> {
    fn supports(&self, action_id: RStr<'_>) -> RResult<(), PluginError> {
        guard(|| self.0.supports(action_id.as_str()))
    }
    fn start(&mut self, request: ActionRequest) -> RResult<(), PluginError> {
        guard(|| self.0.start(&request))
    }
    fn step(&mut self, request: &StepRequest) -> RResult<ActionChunk, PluginError> {
        guard(|| self.0.step(request))
    }
    fn stop(&mut self) -> RResult<(), PluginError> {
        guard(|| self.0.stop())
    }
}

impl<T: Checker> ConditionCheckerFfi for Guarded<T> {
    fn supports(&self, predicate_id: RStr<'_>) -> RResult<(), PluginError> {
        guard(|| self.0.supports(predicate_id.as_str()))
    }
    fn check(&mut self, request: CheckRequest) -> RResult<CheckReply, PluginError> {
        guard(|| self.0.check(&request))
    }
}

impl<T: Expert> ExpertAgentFfi for Guarded<T> {
    fn answer(&mut self, request: ExpertRequest) -> RResult<ExpertReply, PluginError> {
        guard(|| self.0.answer(&request))
    }
}

pub fn robot_box<T: Robot>(t: T) -> RobotBox {
    RobotDriverFfi_TO::from_value(Guarded(t), TD_Opaque)
}

pub fn policy_box<T: Policy>(t: T) -> PolicyBox {
    PolicyBackendFfi_TO::from_value(Guarded(t), TD_Opaque)
}

pub fn checker_box<T: Checker>(t: T) -> CheckerBox {
    ConditionCheckerFfi_TO::from_value(Guarded(t), TD_Opaque)
}

pub fn expert_box<T: Expert>(t: T) -> ExpertBox {
    ExpertAgentFfi_TO::from_value(Guarded(t), TD_Opaque)
}

/// Runs a robot constructor under the guard (used by [`crate::export_plugin!`]).
pub fn build_robot<T: Robot>(
    ctor: impl FnOnce(&Setup, Host) -> Result<T, PluginError>,
    setup: &Setup,
    host: HostBox,
) -> RResult<RobotBox, PluginError> {
    guard(|| ctor(setup, Host::new(host)).map(robot_box))
}

/// Runs a policy constructor under the guard.
pub fn build_policy<T: Policy>(
    ctor: impl FnOnce(&Setup, Host) -> Result<T, PluginError>,
    setup: &Setup,
    host: HostBox,
) -> RResult<PolicyBox, PluginError> {
    guard(|| ctor(setup, Host::new(host)).map(policy_box))
}

/// Runs a checker constructor under the guard.
pub fn build_checker<T: Checker>(
    ctor: impl FnOnce(&Setup, Host) -> Result<T, PluginError>,
    setup: &Setup,
    host: HostBox,
) -> RResult<CheckerBox, PluginError> {
    guard(|| ctor(setup, Host::new(host)).map(checker_box))
}

/// Runs an expert constructor under the guard.
pub fn build_expert<T: Expert>(
    ctor: impl FnOnce(&Setup, Host) -> Result<T, PluginError>,
    setup: &Setup,
    host: HostBox,
) -> RResult<ExpertBox, PluginError> {
    guard(|| ctor(setup, Host::new(host)).map(expert_box))
}

/// The answer of a constructor for a kind the library does not provide.
pub fn not_provided<R>(plugin: &str, kind: PluginKind) -> RResult<R, PluginError> {
    RErr(PluginError::new(
        ErrorKind::NotProvided,
        format!("plugin {plugin} provides no {}", kind.as_str()),
    ))
}

/// Exports a plugin library's root module.
///
/// ```ignore
/// moa_plugin_api::export_plugin! {
///     name: "my-robot",
///     description: "drives my robot",
///     config_example: "port = \"/dev/ttyUSB0\"",
///     robot: |setup, host| MyRobot::new(setup, host),
///     checker: |setup, host| MyChecker::new(setup, host),
/// }
/// ```
/// Each constructor is `FnOnce(&Setup, Host) -> Result<impl Trait, PluginError>`; the
/// kinds left out answer "not provided". The crate must also depend on `abi_stable`
/// (the root-module attribute names it by absolute path). The macro also defines
/// `pub fn root_module()` in the calling module, for tests.
#[macro_export]
macro_rules! export_plugin {
    (
        name: $name:expr,
        description: $description:expr,
        config_example: $config_example:expr
        $(, robot: $robot:expr)?
        $(, policy: $policy:expr)?
        $(, checker: $checker:expr)?
        $(, expert: $expert:expr)?
        $(,)?
    ) => {
        mod __moa_plugin_export {
            use super::*;
            use $crate::abi_stable::prefix_type::PrefixTypeTrait;
            use $crate::abi_stable::std_types::{RResult, RString, RVec};
            use $crate::author::guard;
            use $crate::{HostBox, PluginError, PluginKind, Setup};

            const NAME: &str = $name;

            extern "C" fn manifest() -> RResult<$crate::Manifest, PluginError> {
                guard(|| {
                    let mut kinds = RVec::new();
                    $( let _ = stringify!($robot); kinds.push(PluginKind::RobotDriver); )?
                    $( let _ = stringify!($policy); kinds.push(PluginKind::PolicyBackend); )?
                    $( let _ = stringify!($checker); kinds.push(PluginKind::ConditionChecker); )?
                    $( let _ = stringify!($expert); kinds.push(PluginKind::ExpertAgent); )?
                    Ok($crate::Manifest {
                        name: RString::from(NAME),
                        version: RString::from(env!("CARGO_PKG_VERSION")),
                        api_version: RString::from($crate::API_VERSION),
                        description: RString::from($description),
                        kinds,
                        config_example: RString::from($config_example),
                    })
                })
            }

            #[allow(unreachable_code)]
            extern "C" fn new_robot(setup: Setup, host: HostBox) -> RResult<$crate::RobotBox, PluginError> {
                $( return $crate::author::build_robot($robot, &setup, host); )?
                let _ = (setup, host);
                $crate::author::not_provided(NAME, PluginKind::RobotDriver)
            }

            #[allow(unreachable_code)]
            extern "C" fn new_policy(setup: Setup, host: HostBox) -> RResult<$crate::PolicyBox, PluginError> {
                $( return $crate::author::build_policy($policy, &setup, host); )?
                let _ = (setup, host);
                $crate::author::not_provided(NAME, PluginKind::PolicyBackend)
            }

            #[allow(unreachable_code)]
            extern "C" fn new_checker(setup: Setup, host: HostBox) -> RResult<$crate::CheckerBox, PluginError> {
                $( return $crate::author::build_checker($checker, &setup, host); )?
                let _ = (setup, host);
                $crate::author::not_provided(NAME, PluginKind::ConditionChecker)
            }

            #[allow(unreachable_code)]
            extern "C" fn new_expert(setup: Setup, host: HostBox) -> RResult<$crate::ExpertBox, PluginError> {
                $( return $crate::author::build_expert($expert, &setup, host); )?
                let _ = (setup, host);
                $crate::author::not_provided(NAME, PluginKind::ExpertAgent)
            }

            #[$crate::abi_stable::export_root_module]
            pub fn get_root_module() -> $crate::PluginModRef {
                $crate::PluginMod {
                    manifest,
                    new_robot,
                    new_policy,
                    new_checker,
                    new_expert,
                }
                .leak_into_prefix()
            }
        }

        /// This library's root module, as the console loads it: a test that
        /// drives it (`moa_plugin_api::testing::Harness`) goes through the same
        /// entry points and panic guard.
        #[allow(dead_code)]
        pub fn root_module() -> $crate::PluginModRef {
            __moa_plugin_export::get_root_module()
        }
    };
}
