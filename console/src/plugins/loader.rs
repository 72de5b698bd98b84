//! Finding and loading plugin libraries. Every file is loaded on its own
//! (`lib_header_from_path` + `init_root_module`; libraries are never unloaded),
//! and whatever goes wrong is collected per file as one line, never an abort.

use super::host_services::{ConsoleHost, PluginEvent, PluginEvents};
use super::worker::{CallError, Worker};
use moa_plugin_api::abi_stable::library::{lib_header_from_path, LibraryError};
use moa_plugin_api::abi_stable::std_types::RResult;
use moa_plugin_api::diagnostics::printable;
use moa_plugin_api::{
    CheckerBox, ExpertBox, HostBox, Manifest, PluginError, PluginKind, PluginModRef, PolicyBox,
    RobotBox, Setup,
};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

#[derive(Clone, Serialize)]
pub struct LoadedPlugin {
    #[serde(flatten)]
    pub manifest: ManifestInfo,
    pub path: PathBuf,
    #[serde(skip)]
    module: PluginModRef,
}

impl std::fmt::Debug for LoadedPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPlugin")
            .field("name", &self.manifest.name)
            .field("version", &self.manifest.version)
            .field("path", &self.path)
            .finish()
    }
}

impl LoadedPlugin {
    pub fn provides(&self, kind: PluginKind) -> bool {
        self.manifest.kinds.contains(&kind.as_str())
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct LoadFailure {
    pub path: PathBuf,
    /// One line: what is wrong and what to do.
    pub reason: String,
}

/// Everything found in the plugin directories.
#[derive(Default)]
pub struct Registry {
    pub plugins: Vec<LoadedPlugin>,
    pub failures: Vec<LoadFailure>,
    events: Arc<PluginEvents>,
    llm: Option<Arc<dyn crate::llm::LlmService>>,
}

/// What abi_stable's layout report says first: its first error, the type it is
/// in, and the path of fields that leads there from the root module.
#[derive(Debug, PartialEq, Eq)]
pub struct LayoutSummary {
    pub error: String,
    pub expected: String,
    pub found: String,
    pub type_name: String,
    pub path: Vec<String>,
    /// Every error in the report is "incompatible package versions".
    pub versions_only: bool,
}

/// Reads abi_stable's report (it runs to a thousand lines): its first error,
/// followed down through the errors nested inside it to the innermost, which
/// names the type that changed.
pub fn summarize_layout_report(report: &str) -> Option<LayoutSummary> {
    let lines: Vec<&str> = report.lines().map(str::trim).collect();
    let is_error = |l: &str| l.starts_with("Error:");
    let versions_only = lines
        .iter()
        .filter(|l| is_error(l))
        .all(|l| *l == "Error:incompatible package versions");
    let mut chosen = lines.iter().position(|l| is_error(l))?;
    // "N error(s)inside:" after an error: N > 0 means a nested cause follows.
    while let Some(h) = (chosen + 1..lines.len()).find(|&i| lines[i].ends_with("error(s)inside:")) {
        let nested = lines[h]
            .split_whitespace()
            .next()
            .and_then(|n| n.parse::<usize>().ok())
            .unwrap_or(0);
        match (h + 1..lines.len()).find(|&i| is_error(lines[i])) {
            Some(next) if nested > 0 => chosen = next,
            _ => break,
        }
    }
    let after = |label: &str| {
        lines[chosen..]
            .iter()
            .position(|l| *l == label)
            .and_then(|k| lines.get(chosen + k + 1))
            .map(|v| v.to_string())
            .unwrap_or_default()
    };
    let block_start = lines[..chosen]
        .iter()
        .rposition(|l| l.ends_with("error(s)inside:"))
        .unwrap_or(0);
    let expected_at = lines[block_start..chosen]
        .iter()
        .position(|l| *l == "Layout of expected type:")
        .map_or(chosen, |k| block_start + k);
    let type_name = lines[expected_at..chosen]
        .iter()
        .find_map(|l| l.strip_prefix("type:"))
        .or_else(|| {
            lines[..chosen]
                .iter()
                .rev()
                .find_map(|l| l.strip_prefix("type:"))
        })
        .unwrap_or("?")
        .to_string();
    let path = lines[block_start..expected_at]
        .iter()
        .filter_map(|l| l.strip_prefix("field_name:"))
        .filter(|f| {
            !(f.chars().all(|c| c.is_ascii_digit())
                || f.starts_with("field_")
                || f.starts_with("__")
                || matches!(*f, "obj" | "vtable"))
        })
        .map(str::to_string)
        .collect();
    Some(LayoutSummary {
        error: lines[chosen].trim_start_matches("Error:").to_string(),
        expected: after("Expected:"),
        found: after("Found:"),
        type_name,
        path,
        versions_only,
    })
}

/// The one-line reason for a library error, naming the library by its file (its
/// manifest cannot be read before these checks pass); the full layout report
/// goes to the log, a summary into the line.
fn describe(path: &Path, e: &LibraryError, library_version: Option<&str>) -> String {
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    let ours = moa_plugin_api::API_VERSION;
    match e {
        LibraryError::OpenError { err, .. } => format!("cannot be loaded as a library: {err}"),
        LibraryError::GetSymbolError { .. } => {
            "not a moa plugin (it exports no abi_stable root module)".to_string()
        }
        LibraryError::IncompatibleVersionNumber {
            expected_version,
            actual_version,
            ..
        } => format!(
            "library {file} was built against plugin-api {actual_version}, this console is {expected_version}: rebuild it"
        ),
        LibraryError::AbiInstability(report) => {
            let report = report.to_string();
            tracing::warn!(path = %path.display(), "plugin layout mismatch:\n{report}");
            let summary = summarize_layout_report(&report);
            let theirs = library_version.filter(|v| *v != ours);
            match (theirs, &summary) {
                (Some(theirs), Some(s)) if s.versions_only => format!(
                    "library {file} was built against plugin-api {theirs}, newer than this console's {ours}; the layouts agree, but a console loads no plugin built against a newer plugin-api: rebuild it against {ours}, or update the console"
                ),
                (_, Some(s)) => {
                    let via = if s.path.is_empty() {
                        String::new()
                    } else {
                        format!(" (via {})", s.path.join("."))
                    };
                    let built = theirs
                        .map(|t| format!(" built against plugin-api {t}"))
                        .unwrap_or_default();
                    format!(
                        "library {file}{built} does not match this console's plugin-api {ours}: {} of {}{via}, expected {}, found {} (full report in the log): rebuild it",
                        s.error, s.type_name, s.expected, s.found
                    )
                }
                (_, None) => format!(
                    "library {file} has a layout mismatch with this console's plugin-api {ours} (full report in the log): rebuild it"
                ),
            }
        }
        LibraryError::InvalidAbiHeader(h) => format!(
            "library {file} was built with an incompatible abi_stable (its header {h:?}; this console uses abi_stable 0.11): rebuild it"
        ),
        LibraryError::InvalidCAbi { .. } => {
            format!("library {file} was built by an incompatible Rust compiler (its C ABI checks failed): rebuild it with this console's toolchain")
        }
        LibraryError::RootModule { err, .. } => format!("library {file}: its root module failed: {err}"),
        LibraryError::ParseVersionError(v) => format!("library {file}: its version string is garbled: {v}"),
        LibraryError::Many(list) => list
            .iter()
            .map(|e| describe(path, e, library_version))
            .collect::<Vec<_>>()
            .join("; "),
    }
}

fn manifest_of(module: PluginModRef) -> Result<Manifest, String> {
    match (module.manifest())() {
        RResult::ROk(m) => Ok(m),
        RResult::RErr(e) => Err(format!("its manifest failed: {e}")),
    }
}

/// The longest name, version and description a manifest may give, and the
/// largest config example (what `plugins list` prints, and what the store keeps).
const MAX_NAME: usize = 64;
const MAX_DESCRIPTION: usize = 4096;
const MAX_CONFIG_EXAMPLE: usize = 64 << 10;

/// What the console keeps of a plugin's manifest, checked: a name sessions can
/// refer to, short fields, and no control characters that would reach the
/// operator's terminal (they are escaped; a name or version with one is refused).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ManifestInfo {
    pub name: String,
    pub version: String,
    pub api_version: String,
    pub description: String,
    pub kinds: Vec<&'static str>,
    pub config_example: String,
}

/// Reads a library's manifest, or says in one line which field is wrong.
pub fn read_manifest(m: &Manifest) -> Result<ManifestInfo, String> {
    let name = m.name.as_str();
    if name.is_empty()
        || name.chars().count() > MAX_NAME
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        return Err(format!(
            "its manifest names it {:?}: a plugin name is 1 to {MAX_NAME} ASCII letters, digits, '-', '_' or '.'",
            clipped(name, MAX_NAME)
        ));
    }
    for (field, v) in [("version", &m.version), ("api_version", &m.api_version)] {
        if v.is_empty() || v.chars().count() > MAX_NAME || v.chars().any(char::is_control) {
            return Err(format!(
                "plugin {name}: its manifest's {field} {:?} is not 1 to {MAX_NAME} printable characters",
                clipped(v, MAX_NAME)
            ));
        }
    }
    if m.description.chars().count() > MAX_DESCRIPTION {
        return Err(format!(
            "plugin {name}: its manifest's description is over {MAX_DESCRIPTION} characters"
        ));
    }
    if m.config_example.len() > MAX_CONFIG_EXAMPLE {
        return Err(format!(
            "plugin {name}: its manifest's config_example is over {} KiB",
            MAX_CONFIG_EXAMPLE >> 10
        ));
    }
    let kinds: Vec<&'static str> = PluginKind::ALL
        .iter()
        .filter(|k| m.kinds.contains(k))
        .map(|k| k.as_str())
        .collect();
    if kinds.is_empty() {
        return Err(format!(
            "plugin {name}: its manifest declares no kind (expert, policy, robot or checker)"
        ));
    }
    Ok(ManifestInfo {
        name: name.to_string(),
        version: m.version.to_string(),
        api_version: m.api_version.to_string(),
        description: escape_controls(&m.description, false),
        kinds,
        config_example: escape_controls(&m.config_example, true),
    })
}

fn clipped(s: &str, n: usize) -> String {
    s.chars().take(n).collect()
}

/// Control characters escaped (newlines and tabs kept where asked).
fn escape_controls(s: &str, keep_lines: bool) -> String {
    if !keep_lines {
        return printable(s).into_owned();
    }
    s.split('\n')
        .map(|line| {
            line.split('\t')
                .map(printable)
                .collect::<Vec<_>>()
                .join("\t")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn load_file(path: &Path) -> Result<LoadedPlugin, String> {
    let header = lib_header_from_path(path).map_err(|e| describe(path, &e, None))?;
    let version = header.version_strings().version.as_str();
    let module = header
        .init_root_module::<PluginModRef>()
        .map_err(|e| describe(path, &e, Some(version)))?;
    let file = path.file_name().unwrap_or_default().to_string_lossy();
    let m = manifest_of(module)
        .and_then(|m| read_manifest(&m))
        .map_err(|e| format!("library {file}: {e}"))?;
    Ok(LoadedPlugin {
        manifest: m,
        path: path.to_path_buf(),
        module,
    })
}

/// Native code runs with the operator's rights, and loading a library runs its
/// constructors before anything else is known of it. So before it is opened:
/// its real path (symlinks resolved), and every directory up to the root, must
/// belong to root or to this user, and nobody else may write to them (a sticky
/// directory such as /tmp excepted: others cannot replace what is in it).
fn untrusted(path: &Path) -> Option<String> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let real = match std::fs::canonicalize(path) {
            Ok(r) => r,
            Err(e) => return Some(format!("cannot resolve {}: {e}", path.display())),
        };
        // SAFETY: geteuid has no preconditions and cannot fail.
        let me = unsafe { libc::geteuid() };
        let mut at: Option<&Path> = Some(real.as_path());
        let mut first = true;
        while let Some(p) = at {
            let meta = match std::fs::metadata(p) {
                Ok(m) => m,
                Err(e) => return Some(format!("cannot read {}: {e}", p.display())),
            };
            let what = if first && meta.is_file() {
                "library"
            } else {
                "directory"
            };
            if meta.uid() != 0 && meta.uid() != me {
                return Some(format!(
                    "{what} {} belongs to uid {}, neither root nor you; refusing to load native code from it",
                    p.display(),
                    meta.uid()
                ));
            }
            let sticky = meta.mode() & 0o1000 != 0;
            if meta.mode() & 0o022 != 0 && !(meta.is_dir() && sticky) {
                let who = if meta.mode() & 0o002 != 0 {
                    "anyone"
                } else {
                    "its group"
                };
                return Some(format!(
                    "{what} {} can be written by {who}; refusing to load native code from it (chmod go-w {})",
                    p.display(),
                    p.display()
                ));
            }
            first = false;
            at = p.parent();
        }
        None
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

/// The SHA-256 of a file, in hex.
pub fn sha256_hex(path: &Path) -> std::io::Result<String> {
    use sha2::Digest;
    let mut f = std::fs::File::open(path)?;
    let mut h = sha2::Sha256::new();
    std::io::copy(&mut f, &mut h)?;
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Loads every library (`.so`, `.dylib` or `.dll`, by platform) in `dirs`.
pub fn load_dirs(dirs: &[PathBuf]) -> Registry {
    load_dirs_pinned(dirs, None)
}

/// As `load_dirs`; with `pins` (file name → SHA-256), a library is loaded only
/// when its hash is the one pinned.
pub fn load_dirs_pinned(
    dirs: &[PathBuf],
    pins: Option<&std::collections::BTreeMap<String, String>>,
) -> Registry {
    let mut reg = Registry::default();
    for dir in dirs {
        let fail = |reg: &mut Registry, path: &Path, reason: String| {
            tracing::warn!(path = %path.display(), "plugin refused: {reason}");
            reg.failures.push(LoadFailure {
                path: path.to_path_buf(),
                reason,
            });
        };
        if dir.exists() {
            if let Some(reason) = untrusted(dir) {
                fail(&mut reg, dir, format!("plugin directory refused: {reason}"));
                continue;
            }
        }
        let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
            Ok(entries) => entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.is_file()
                        && p.extension().and_then(|e| e.to_str())
                            == Some(std::env::consts::DLL_EXTENSION)
                })
                .collect(),
            Err(e) => {
                fail(
                    &mut reg,
                    dir,
                    format!("plugin directory cannot be read: {e}"),
                );
                continue;
            }
        };
        files.sort();
        for path in files {
            if let Some(reason) = untrusted(&path) {
                fail(&mut reg, &path, reason);
                continue;
            }
            if let Some(pins) = pins {
                let file = path
                    .file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .to_string();
                match (pins.get(&file), sha256_hex(&path)) {
                    (None, _) => {
                        fail(&mut reg, &path, format!("library {file} is not pinned in [plugin_sha256]; refusing to load it"));
                        continue;
                    }
                    (Some(want), Ok(got)) if !want.eq_ignore_ascii_case(&got) => {
                        fail(&mut reg, &path, format!("library {file} has SHA-256 {got}, the session pins {want}; refusing to load it"));
                        continue;
                    }
                    (_, Err(e)) => {
                        fail(
                            &mut reg,
                            &path,
                            format!("library {file} cannot be read: {e}"),
                        );
                        continue;
                    }
                    _ => {}
                }
            }
            match load_file(&path) {
                Ok(p) => {
                    if let Some(first) = reg
                        .plugins
                        .iter()
                        .find(|q| q.manifest.name == p.manifest.name)
                    {
                        let reason = format!(
                            "plugin '{}' is already loaded from {}; this copy is ignored",
                            p.manifest.name,
                            first.path.display()
                        );
                        fail(&mut reg, &path, reason);
                    } else {
                        tracing::info!(plugin = %p.manifest.name, version = %p.manifest.version, path = %path.display(), "plugin loaded");
                        reg.plugins.push(p);
                    }
                }
                Err(reason) => fail(&mut reg, &path, reason),
            }
        }
    }
    reg
}

/// Creating an instance failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum InstanceError {
    #[error("no plugin named '{name}' is loaded{hint}")]
    Unknown { name: String, hint: String },
    #[error("plugin {plugin} provides no {kind} (it provides {provides})")]
    WrongKind {
        plugin: String,
        kind: &'static str,
        provides: String,
    },
    #[error("plugin {plugin} ({kind} '{instance}'): constructor failed: {error}")]
    Constructor {
        plugin: String,
        kind: &'static str,
        instance: String,
        error: PluginError,
    },
    #[error(transparent)]
    Call(#[from] CallError),
    #[error("cannot start a worker thread: {0}")]
    Thread(String),
}

impl Registry {
    /// The models plugins reach through the host's `llm` service.
    pub fn set_llm(&mut self, llm: Arc<dyn crate::llm::LlmService>) {
        self.llm = Some(llm);
    }

    pub fn llm(&self) -> Option<Arc<dyn crate::llm::LlmService>> {
        self.llm.clone()
    }

    pub fn get(&self, name: &str) -> Option<&LoadedPlugin> {
        self.plugins.iter().find(|p| p.manifest.name == name)
    }

    /// Events the plugins emitted since the last drain (none once a sink is set).
    pub fn drain_events(&self) -> Vec<PluginEvent> {
        self.events.drain()
    }

    /// Plugin events: their sink and the clock that stamps them.
    pub fn events(&self) -> &Arc<PluginEvents> {
        &self.events
    }

    fn find(&self, name: &str, kind: PluginKind) -> Result<&LoadedPlugin, InstanceError> {
        let Some(p) = self.get(name) else {
            let failed = self
                .failures
                .iter()
                .find(|f| {
                    f.path
                        .file_stem()
                        .map(|s| s.to_string_lossy().replace('_', "-").contains(name))
                        .unwrap_or(false)
                })
                .map(|f| format!(" ({} was refused: {})", f.path.display(), f.reason));
            // A directory that could not be read is the likely cause.
            let dir_failed = || {
                self.failures
                    .iter()
                    .find(|f| f.reason.starts_with("plugin directory"))
                    .map(|f| format!(" ({}: {})", f.path.display(), f.reason))
            };
            let hint = failed.or_else(dir_failed).unwrap_or_else(|| {
                crate::text::did_you_mean(
                    name,
                    self.plugins.iter().map(|p| p.manifest.name.as_str()),
                )
            });
            return Err(InstanceError::Unknown {
                name: name.into(),
                hint,
            });
        };
        if !p.provides(kind) {
            return Err(InstanceError::WrongKind {
                plugin: p.manifest.name.clone(),
                kind: kind.as_str(),
                provides: p.manifest.kinds.join(", "),
            });
        }
        Ok(p)
    }

    /// Runs a constructor on its own thread (it may hang too), then gives the
    /// instance a worker of its own.
    fn construct<T: Send + 'static>(
        &self,
        name: &str,
        kind: PluginKind,
        setup: Setup,
        budget: Duration,
        ctor: impl FnOnce(PluginModRef, Setup, HostBox) -> RResult<T, PluginError> + Send + 'static,
    ) -> Result<Worker<T>, InstanceError> {
        let p = self.find(name, kind)?;
        let module = p.module;
        let instance = setup.instance.to_string();
        let who = format!(
            "plugin {} ({} '{}')",
            p.manifest.name,
            kind.as_str(),
            instance
        );
        let host = ConsoleHost::new(
            &p.manifest.name,
            Some(&instance),
            self.events.clone(),
            self.llm.clone(),
        )
        .boxed();
        let mut tmp = Worker::spawn(format!("{who} constructor"), ())
            .map_err(|e| InstanceError::Thread(e.to_string()))?;
        let built = tmp.call("new", budget, move |_| ctor(module, setup, host))?;
        match built {
            RResult::ROk(value) => {
                Worker::spawn(who, value).map_err(|e| InstanceError::Thread(e.to_string()))
            }
            RResult::RErr(error) => Err(InstanceError::Constructor {
                plugin: p.manifest.name.clone(),
                kind: kind.as_str(),
                instance,
                error,
            }),
        }
    }

    pub fn new_robot(
        &self,
        plugin: &str,
        setup: Setup,
        budget: Duration,
    ) -> Result<Worker<RobotBox>, InstanceError> {
        self.construct(plugin, PluginKind::RobotDriver, setup, budget, |m, s, h| {
            (m.new_robot())(s, h)
        })
    }

    pub fn new_policy(
        &self,
        plugin: &str,
        setup: Setup,
        budget: Duration,
    ) -> Result<Worker<PolicyBox>, InstanceError> {
        self.construct(
            plugin,
            PluginKind::PolicyBackend,
            setup,
            budget,
            |m, s, h| (m.new_policy())(s, h),
        )
    }

    pub fn new_checker(
        &self,
        plugin: &str,
        setup: Setup,
        budget: Duration,
    ) -> Result<Worker<CheckerBox>, InstanceError> {
        self.construct(
            plugin,
            PluginKind::ConditionChecker,
            setup,
            budget,
            |m, s, h| (m.new_checker())(s, h),
        )
    }

    pub fn new_expert(
        &self,
        plugin: &str,
        setup: Setup,
        budget: Duration,
    ) -> Result<Worker<ExpertBox>, InstanceError> {
        self.construct(plugin, PluginKind::ExpertAgent, setup, budget, |m, s, h| {
            (m.new_expert())(s, h)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use moa_plugin_api::abi_stable::std_types::{RString, RVec};

    fn manifest(name: &str, description: &str, kinds: Vec<PluginKind>) -> Manifest {
        Manifest {
            name: RString::from(name),
            version: RString::from("1.0.0"),
            api_version: RString::from(moa_plugin_api::API_VERSION),
            description: RString::from(description),
            kinds: RVec::from(kinds),
            config_example: RString::from("[policies.p]\nplugin = \"x\"\n"),
        }
    }

    #[test]
    fn a_manifest_reads_with_its_kinds_in_order_and_controls_escaped() {
        let m = manifest(
            "sim-aloha",
            "a robot\x1b[2J",
            vec![PluginKind::ConditionChecker, PluginKind::RobotDriver],
        );
        let info = read_manifest(&m).unwrap();
        assert_eq!(info.kinds, vec!["robot", "checker"]);
        assert_eq!(info.description, "a robot\\u{1b}[2J");
        assert!(info.config_example.contains('\n'));
    }

    #[test]
    fn a_bad_manifest_is_refused_in_one_line_naming_the_field() {
        let cases = [
            (
                manifest("", "", vec![PluginKind::RobotDriver]),
                "names it \"\"",
            ),
            (
                manifest("a b", "", vec![PluginKind::RobotDriver]),
                "names it \"a b\"",
            ),
            (manifest("ok", "", vec![]), "declares no kind"),
            (
                manifest(
                    "ok",
                    &"x".repeat(MAX_DESCRIPTION + 1),
                    vec![PluginKind::PolicyBackend],
                ),
                "description is over",
            ),
        ];
        for (m, want) in cases {
            let e = read_manifest(&m).unwrap_err();
            assert!(e.contains(want), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
        let mut m = manifest("ok", "", vec![PluginKind::PolicyBackend]);
        m.version = RString::from("1\n2");
        let e = read_manifest(&m).unwrap_err();
        assert!(e.contains("version \"1\\n2\""), "{e}");
    }
}
