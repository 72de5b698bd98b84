//! How a session's first `run` ran (its output folder, runs, seed, clock,
//! outcome record and monitors), kept in the store so that a resume runs the
//! same way without the operator typing the flags again. Paths are absolute:
//! a resume may be typed in another folder.

use super::options::ExecOptions;
use crate::monitor::settings::Monitors;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeptOptions {
    pub out_dir: PathBuf,
    pub runs: u32,
    pub seed: u64,
    pub time_scale: f64,
    #[serde(default)]
    pub record: Option<PathBuf>,
    #[serde(default)]
    pub groot2: Option<String>,
    /// Groot2's hooks were allowed, and a hold's bound (seconds).
    #[serde(default)]
    pub groot2_hooks: bool,
    #[serde(default)]
    pub groot2_hold_s: Option<f64>,
    #[serde(default)]
    pub foxglove: Option<String>,
    #[serde(default)]
    pub btlog: Option<PathBuf>,
    #[serde(default)]
    pub btdb: Option<PathBuf>,
    #[serde(default)]
    pub mcap: Option<PathBuf>,
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

impl KeptOptions {
    pub fn of(opts: &ExecOptions, out_dir: &Path) -> KeptOptions {
        let m = &opts.monitors;
        KeptOptions {
            out_dir: absolute(out_dir),
            runs: opts.runs,
            seed: opts.seed,
            time_scale: opts.time_scale.get(),
            record: opts.record.as_deref().map(absolute),
            groot2: m.groot2.map(|a| a.to_string()),
            groot2_hooks: m.groot2_hooks,
            groot2_hold_s: Some(m.groot2_hold.as_secs_f64()),
            foxglove: m.foxglove.map(|a| a.to_string()),
            btlog: m.btlog.as_deref().map(absolute),
            btdb: m.btdb.as_deref().map(absolute),
            mcap: m.mcap.as_deref().map(absolute),
        }
    }

    /// The monitors as the first run had them, except that a recording file
    /// the first run wrote is not written over: the resumed one goes to
    /// `name.resumeN.ext`, the first N free (the session's BT.CPP SQLite log is
    /// appended to).
    pub fn monitors(&self) -> Result<Monitors, String> {
        let addr = |what: &str, a: &Option<String>| {
            a.as_deref()
                .map(|s| {
                    crate::monitor::settings::parse_addr(s)
                        .map_err(|e| format!("the kept {what} address {s}: {e}"))
                })
                .transpose()
        };
        let groot2_hold = match self.groot2_hold_s {
            Some(s) => crate::monitor::settings::hold(s)
                .map_err(|e| format!("the kept groot2_hold_s {e}"))?,
            None => Monitors::default().groot2_hold,
        };
        Ok(Monitors {
            groot2: addr("groot2", &self.groot2)?,
            groot2_hooks: self.groot2_hooks,
            groot2_hold,
            foxglove: addr("foxglove", &self.foxglove)?,
            btlog: self.btlog.as_deref().map(not_over),
            btlog_overwrite: false,
            btdb: self.btdb.clone(),
            btdb_append: true,
            mcap: self.mcap.as_deref().map(not_over),
        })
    }
}

/// `path`, or the first `stem.resumeN.ext` that does not exist when it does.
pub fn not_over(path: &Path) -> PathBuf {
    // A symbolic link, even a dangling one, is taken.
    let free = |p: &Path| p.symlink_metadata().is_err();
    if free(path) {
        return path.to_path_buf();
    }
    // Bounded: a folder with this many resumed recordings gets the last name.
    (1..=10_000)
        .map(|n| crate::monitor::settings::with_suffix(path, &format!(".resume{n}")))
        .find(|p| free(p))
        .unwrap_or_else(|| crate::monitor::settings::with_suffix(path, ".resume"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_the_first_run_wrote_is_not_written_over() {
        let dir = tempfile::tempdir().unwrap();
        let mcap = dir.path().join("run.mcap");
        assert_eq!(not_over(&mcap), mcap);
        std::fs::write(&mcap, b"first").unwrap();
        assert_eq!(not_over(&mcap), dir.path().join("run.resume1.mcap"));
        std::fs::write(dir.path().join("run.resume1.mcap"), b"second").unwrap();
        assert_eq!(not_over(&mcap), dir.path().join("run.resume2.mcap"));
    }

    #[test]
    fn the_options_read_back_as_they_were_kept() {
        let opts = ExecOptions {
            runs: 2,
            seed: 9,
            time_scale: crate::exec::TimeScale::REAL,
            record: Some(PathBuf::from("outcomes.jsonl")),
            watch: crate::exec::WatchSpeed::new(1.0),
            monitors: Monitors {
                groot2: Some("127.0.0.1:1667".parse().unwrap()),
                mcap: Some(PathBuf::from("/nonexistent/run.mcap")),
                ..Monitors::default()
            },
        };
        let kept = KeptOptions::of(&opts, Path::new("plans"));
        assert!(kept.out_dir.is_absolute() && kept.record.as_ref().unwrap().is_absolute());
        let back: KeptOptions =
            serde_json::from_str(&serde_json::to_string(&kept).unwrap()).unwrap();
        assert_eq!(back, kept);
        let m = back.monitors().unwrap();
        assert_eq!(m.groot2, opts.monitors.groot2);
        assert_eq!(m.mcap, opts.monitors.mcap);
    }
}
