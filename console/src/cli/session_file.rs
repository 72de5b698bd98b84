//! The session file as every command that reads one takes it: first on the
//! line (`run SESSION.toml`, `plan SESSION.toml`, `exec SESSION.toml TREE.xml`),
//! or `--config SESSION.toml`, the older spelling, kept.

use anyhow::{bail, Result};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Default)]
pub struct SessionFile {
    /// The session config (TOML): plugins, robot, policies, checkers, models,
    /// experts, vocabulary; or give it with --config.
    #[arg(value_name = "SESSION.toml")]
    file: Option<PathBuf>,
    /// The session config, as a flag (the same as SESSION.toml first on the line).
    #[arg(long = "config", value_name = "SESSION.toml")]
    config: Option<PathBuf>,
}

impl SessionFile {
    /// The one session file given; `command` names the command in the error.
    pub fn path(&self, command: &str) -> Result<PathBuf> {
        match (&self.file, &self.config) {
            (Some(f), None) | (None, Some(f)) => Ok(f.clone()),
            (Some(a), Some(b)) => bail!(
                "{command}: two session files ({} and --config {}): give one",
                a.display(),
                b.display()
            ),
            (None, None) => {
                bail!("{command}: give the session file: moa-console {command} SESSION.toml …")
            }
        }
    }

    /// The session file and the one file after it (`exec SESSION.toml
    /// TREE.xml`); with --config, the one file on the line is that other one
    /// (`exec TREE.xml --config SESSION.toml`).
    pub fn and(
        &self,
        other: Option<&Path>,
        command: &str,
        what: &str,
    ) -> Result<(PathBuf, PathBuf)> {
        match (self.file.as_deref(), self.config.as_deref(), other) {
            (Some(s), None, Some(o)) | (Some(o), Some(s), None) | (None, Some(s), Some(o)) => {
                Ok((s.to_path_buf(), o.to_path_buf()))
            }
            (Some(_), Some(_), Some(_)) => bail!(
                "{command}: two session files (the first file and --config): give one"
            ),
            _ => bail!("{command}: give the session file and {what}: moa-console {command} SESSION.toml {what}"),
        }
    }

    /// The session file if one was given (`plugins list` may have none).
    pub fn optional(&self, command: &str) -> Result<Option<PathBuf>> {
        match (&self.file, &self.config) {
            (None, None) => Ok(None),
            _ => self.path(command).map(Some),
        }
    }
}

/// The command that resumes session `id` of `file`, as the user can paste it:
/// the program as it was started (`./target/debug/moa-console` when it was
/// started by a path, `moa-console` from PATH) and the file shell-quoted where
/// it must be.
pub fn resume_command(command: &str, file: &Path, id: &str) -> String {
    let program = std::env::args_os()
        .next()
        .map(PathBuf::from)
        .filter(|p| p.components().count() > 1)
        .map_or_else(|| "moa-console".to_string(), |p| shell_word(&p));
    format!("{program} {command} {} --resume {id}", shell_word(file))
}

/// `p` as one shell word: as it is when it holds only safe characters, else
/// in single quotes (a `'` inside written `'\''`).
fn shell_word(p: &Path) -> String {
    let s = p.to_string_lossy();
    let safe = |c: char| c.is_ascii_alphanumeric() || "/._-+:@%,=".contains(c);
    if !s.is_empty() && s.chars().all(safe) {
        return s.into_owned();
    }
    format!("'{}'", s.replace('\'', "'\\''"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn given(file: Option<&str>, config: Option<&str>) -> SessionFile {
        SessionFile {
            file: file.map(PathBuf::from),
            config: config.map(PathBuf::from),
        }
    }

    #[test]
    fn the_session_file_is_first_or_behind_config_and_never_both() {
        let p = |f, c| given(f, c).path("plan").map_err(|e| e.to_string());
        assert_eq!(p(Some("s.toml"), None).unwrap(), Path::new("s.toml"));
        assert_eq!(p(None, Some("s.toml")).unwrap(), Path::new("s.toml"));
        assert_eq!(
            p(Some("a.toml"), Some("b.toml")).unwrap_err(),
            "plan: two session files (a.toml and --config b.toml): give one"
        );
        assert_eq!(
            p(None, None).unwrap_err(),
            "plan: give the session file: moa-console plan SESSION.toml …"
        );
        assert_eq!(given(None, None).optional("plugins list").unwrap(), None);
    }

    #[test]
    fn exec_takes_the_session_then_the_tree_or_the_tree_and_config() {
        let t = Some(Path::new("t.xml"));
        let both = |f, c, o| {
            given(f, c)
                .and(o, "exec", "TREE.xml")
                .map_err(|e| e.to_string())
        };
        let want = (PathBuf::from("s.toml"), PathBuf::from("t.xml"));
        assert_eq!(both(Some("s.toml"), None, t).unwrap(), want);
        assert_eq!(both(Some("t.xml"), Some("s.toml"), None).unwrap(), want);
        assert_eq!(both(None, Some("s.toml"), t).unwrap(), want);
        assert!(both(Some("a"), Some("s.toml"), t)
            .unwrap_err()
            .contains("two session files"));
        assert_eq!(
            both(Some("s.toml"), None, None).unwrap_err(),
            "exec: give the session file and TREE.xml: moa-console exec SESSION.toml TREE.xml"
        );
    }

    #[test]
    fn a_path_with_spaces_or_quotes_is_one_shell_word() {
        assert_eq!(
            shell_word(Path::new("examples/demo.toml")),
            "examples/demo.toml"
        );
        assert_eq!(shell_word(Path::new("my runs/a.toml")), "'my runs/a.toml'");
        assert_eq!(shell_word(Path::new("it's.toml")), "'it'\\''s.toml'");
        let line = resume_command("run", Path::new("a b.toml"), "s1");
        assert!(line.ends_with(" run 'a b.toml' --resume s1"), "{line}");
    }
}
