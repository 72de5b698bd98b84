//! `[monitor]` in a session file (and the flags over it): which monitors a run
//! serves and which log files it writes.

use serde::Deserialize;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How long a Groot2 breakpoint may hold the robot unless the session says
/// (`groot2_hold_s`), and the most it may say.
pub const GROOT2_HOLD_S: f64 = 60.0;
pub const GROOT2_HOLD_MAX_S: f64 = 600.0;

/// As written in the session file; addresses are checked by [`parse_addr`].
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MonitorSettings {
    /// Serve Groot2's protocol here ("127.0.0.1:1667", or a bare port).
    pub groot2: Option<String>,
    /// Let Groot2 clients set breakpoints and replace hooks (off: watching only).
    #[serde(default)]
    pub groot2_hooks: bool,
    /// The longest a Groot2 breakpoint holds the robot, seconds (an action's
    /// budget when that is shorter) [default: 60, at most 600].
    pub groot2_hold_s: Option<f64>,
    /// Serve Foxglove's WebSocket protocol here ("127.0.0.1:8765").
    pub foxglove: Option<String>,
    /// Write BT.CPP's FileLogger2 `.btlog` of each run here.
    pub btlog: Option<PathBuf>,
    /// Replace a `.btlog` that is already there (else it is refused).
    #[serde(default)]
    pub btlog_overwrite: bool,
    /// Write BT.CPP's SqliteLogger `.db3`/`.btdb` here (the session's runs
    /// append).
    pub btdb: Option<PathBuf>,
    /// Add to a `.btdb` that was there before the session (else it is refused).
    #[serde(default)]
    pub btdb_append: bool,
    /// Record each run's channels to this MCAP file.
    pub mcap: Option<PathBuf>,
}

/// What a run serves and writes, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Monitors {
    pub groot2: Option<SocketAddr>,
    /// Groot2 clients may set breakpoints and replace hooks.
    pub groot2_hooks: bool,
    /// The longest a Groot2 breakpoint holds the robot.
    pub groot2_hold: Duration,
    pub foxglove: Option<SocketAddr>,
    pub btlog: Option<PathBuf>,
    /// A `.btlog` already there is replaced, not refused.
    pub btlog_overwrite: bool,
    pub btdb: Option<PathBuf>,
    /// A `.btdb` already there is added to, not refused.
    pub btdb_append: bool,
    pub mcap: Option<PathBuf>,
}

impl Default for Monitors {
    fn default() -> Monitors {
        Monitors {
            groot2: None,
            groot2_hooks: false,
            groot2_hold: Duration::from_secs_f64(GROOT2_HOLD_S),
            foxglove: None,
            btlog: None,
            btlog_overwrite: false,
            btdb: None,
            btdb_append: false,
            mcap: None,
        }
    }
}

impl Monitors {
    /// Some server or log file is asked for.
    pub fn any(&self) -> bool {
        self.groot2.is_some()
            || self.foxglove.is_some()
            || self.btlog.is_some()
            || self.btdb.is_some()
            || self.mcap.is_some()
    }

    /// Hooks asked for with no Groot2 server to take them: an error naming
    /// `what` (the flag or the key).
    pub fn check(&self, what: &str) -> Result<(), String> {
        if self.groot2_hooks && self.groot2.is_none() {
            return Err(format!(
                "{what}: Groot2's hooks need its server (--groot2, or [monitor] groot2)"
            ));
        }
        Ok(())
    }
}

/// `groot2_hold_s` checked: a number of seconds above 0 and at most
/// [`GROOT2_HOLD_MAX_S`].
pub fn hold(s: f64) -> Result<Duration, String> {
    if !(s > 0.0 && s <= GROOT2_HOLD_MAX_S) {
        return Err(format!(
            "{} s: give a number of seconds above 0 and at most {GROOT2_HOLD_MAX_S}",
            moa_plugin_api::diagnostics::number(s)
        ));
    }
    Ok(Duration::from_secs_f64(s))
}

impl MonitorSettings {
    /// Checked, paths relative to `base` (the session file's folder); `what`
    /// names the place for errors ("session.toml [monitor]").
    pub fn resolve(&self, base: &Path, what: &str) -> Result<Monitors, String> {
        let addr = |key: &str, v: &Option<String>| {
            v.as_deref()
                .map(|s| parse_addr(s).map_err(|e| format!("{what} {key} = \"{s}\": {e}")))
                .transpose()
        };
        let path = |p: &Option<PathBuf>| p.as_ref().map(|p| base.join(p));
        let groot2_hold = self
            .groot2_hold_s
            .map(|s| hold(s).map_err(|e| format!("{what} groot2_hold_s = {e}")))
            .transpose()?
            .unwrap_or(Duration::from_secs_f64(GROOT2_HOLD_S));
        Ok(Monitors {
            groot2: addr("groot2", &self.groot2)?,
            groot2_hooks: self.groot2_hooks,
            groot2_hold,
            foxglove: addr("foxglove", &self.foxglove)?,
            btlog: path(&self.btlog),
            btlog_overwrite: self.btlog_overwrite,
            btdb: path(&self.btdb),
            btdb_append: self.btdb_append,
            mcap: path(&self.mcap),
        })
    }
}

/// "PORT" (loopback) or "IP:PORT". Another interface than loopback only when
/// it is written out; names are not resolved. The port after it must exist
/// too (Groot2's publisher).
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    let addr = match s.parse::<u16>() {
        Ok(port) => SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port),
        Err(_) => s
            .parse::<SocketAddr>()
            .map_err(|_| "give a port, or an IP address and a port (127.0.0.1:1667)".to_string())?,
    };
    if addr.port() == 0 || addr.port() == u16::MAX {
        return Err("the port must be between 1 and 65534".into());
    }
    Ok(addr)
}

/// The file of run `k` (from 0) of a session: the path itself for the first,
/// `name-k.ext` after it, so that `--runs K` keeps every run's log.
pub fn per_run(path: &Path, k: u32) -> PathBuf {
    if k == 0 {
        return path.to_path_buf();
    }
    with_suffix(path, &format!("-{k}"))
}

/// The `.btlog` a run goes on in after its `n`-th repair (from 1): FileLogger2
/// holds one tree per file, so `name.repairN.ext` beside the run's own.
pub fn after_repair(path: &Path, n: u32) -> PathBuf {
    with_suffix(path, &format!(".repair{n}"))
}

/// `path` with `suffix` between its stem and its extension.
pub fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}{suffix}.{}", ext.to_string_lossy()),
        None => format!("{stem}{suffix}"),
    };
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_default_to_loopback_and_leave_room_for_the_publisher() {
        assert_eq!(
            parse_addr("1667").unwrap(),
            "127.0.0.1:1667".parse().unwrap()
        );
        assert_eq!(
            parse_addr("0.0.0.0:1700").unwrap(),
            "0.0.0.0:1700".parse().unwrap()
        );
        assert!(parse_addr("65535").unwrap_err().contains("65534"));
        assert!(parse_addr("localhost:1667")
            .unwrap_err()
            .contains("IP address"));
        let s = MonitorSettings {
            groot2: Some("x".into()),
            ..Default::default()
        };
        let e = s.resolve(Path::new("."), "s.toml [monitor]").unwrap_err();
        assert!(e.starts_with("s.toml [monitor] groot2 = \"x\": "), "{e}");
    }

    #[test]
    fn hooks_are_off_unless_asked_for_and_a_hold_is_bounded() {
        let m = MonitorSettings::default()
            .resolve(Path::new("."), "[monitor]")
            .unwrap();
        assert!(!m.groot2_hooks);
        assert_eq!(m.groot2_hold, Duration::from_secs(60));
        for bad in [0.0, -1.0, 601.0, f64::NAN, f64::INFINITY] {
            let s = MonitorSettings {
                groot2_hold_s: Some(bad),
                ..Default::default()
            };
            let e = s.resolve(Path::new("."), "[monitor]").unwrap_err();
            assert!(e.starts_with("[monitor] groot2_hold_s = "), "{e}");
            assert!(!e.contains('\n'));
        }
        let hooks_alone = Monitors {
            groot2_hooks: true,
            ..Monitors::default()
        };
        assert!(hooks_alone.check("--groot2-hooks").is_err());
        assert!(!hooks_alone.any(), "hooks alone serve nothing");
    }

    #[test]
    fn later_runs_get_their_own_files() {
        assert_eq!(
            per_run(Path::new("a/run.btlog"), 0),
            Path::new("a/run.btlog")
        );
        assert_eq!(
            per_run(Path::new("a/run.btlog"), 2),
            Path::new("a/run-2.btlog")
        );
    }
}
