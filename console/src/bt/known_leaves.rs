//! The `--leaves FILE` list of action and condition IDs a session can bind.
//!
//! Plain text: one ID per line, optionally `action:` or `condition:` before it,
//! `#` starts a comment. TOML (`.toml`): `actions = [..]` and `conditions = [..]`,
//! each an array of IDs or a table of ID = description.

use super::schema::LeafKind;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Default)]
pub struct KnownLeaves {
    /// ID → kind (None when the list does not say).
    ids: BTreeMap<String, Option<LeafKind>>,
}

#[derive(Debug, thiserror::Error)]
pub enum KnownLeavesError {
    #[error("{file}: {message}")]
    Read { file: String, message: String },
    /// Not TOML: `file:line:col: key: message`.
    #[error("{0}")]
    Toml(String),
    #[error("{file}:{line}: {message}")]
    Line {
        file: String,
        line: usize,
        message: String,
    },
}

impl KnownLeaves {
    pub fn from_ids<I: IntoIterator<Item = (String, Option<LeafKind>)>>(ids: I) -> Self {
        KnownLeaves {
            ids: ids.into_iter().collect(),
        }
    }

    pub fn load(path: &Path) -> Result<Self, KnownLeavesError> {
        let file = path.display().to_string();
        let text = crate::input::read_text(path).map_err(|e| KnownLeavesError::Read {
            file: file.clone(),
            message: e.reason(),
        })?;
        if path.extension().is_some_and(|e| e == "toml") {
            Self::parse_toml(&text, &file)
        } else {
            Self::parse_lines(&text, &file)
        }
    }

    pub fn parse_lines(text: &str, file: &str) -> Result<Self, KnownLeavesError> {
        let mut ids = BTreeMap::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let (kind, id) = match line.split_once(':') {
                Some((k, id)) => {
                    let kind = match k.trim().to_ascii_lowercase().as_str() {
                        "action" => LeafKind::Action,
                        "condition" => LeafKind::Condition,
                        other => {
                            return Err(KnownLeavesError::Line {
                                file: file.into(),
                                line: i + 1,
                                message: format!(
                                    "unknown kind {other:?} (expected action: or condition:)"
                                ),
                            })
                        }
                    };
                    (Some(kind), id.trim())
                }
                None => (None, line),
            };
            if let Some(problem) = super::schema::name_problem(id, false) {
                return Err(KnownLeavesError::Line {
                    file: file.into(),
                    line: i + 1,
                    message: format!("{id:?} is not a valid node ID: {problem}"),
                });
            }
            ids.insert(id.to_string(), kind);
        }
        Ok(KnownLeaves { ids })
    }

    pub fn parse_toml(text: &str, file: &str) -> Result<Self, KnownLeavesError> {
        let value: toml::Table = toml::from_str(text)
            .map_err(|e| KnownLeavesError::Toml(crate::input::toml_error(text, file, &e)))?;
        let mut ids = BTreeMap::new();
        for (key, kind) in [
            ("actions", LeafKind::Action),
            ("conditions", LeafKind::Condition),
        ] {
            match value.get(key) {
                None => {}
                Some(toml::Value::Array(a)) => {
                    for v in a {
                        let Some(id) = v.as_str() else {
                            return Err(KnownLeavesError::Read {
                                file: file.into(),
                                message: format!("`{key}` must hold strings, found {v}"),
                            });
                        };
                        ids.insert(id.to_string(), Some(kind));
                    }
                }
                Some(toml::Value::Table(t)) => {
                    ids.extend(t.keys().map(|id| (id.clone(), Some(kind))));
                }
                Some(other) => {
                    return Err(KnownLeavesError::Read {
                        file: file.into(),
                        message: format!(
                            "`{key}` must be an array of IDs or a table, found {}",
                            other.type_str()
                        ),
                    })
                }
            }
        }
        if let Some(unknown) = value.keys().find(|k| *k != "actions" && *k != "conditions") {
            return Err(KnownLeavesError::Read {
                file: file.into(),
                message: format!("unknown key `{unknown}` (expected `actions` and `conditions`)"),
            });
        }
        Ok(KnownLeaves { ids })
    }

    /// `Some(kind)` when the ID is listed (kind may be unknown).
    pub fn kind_of(&self, id: &str) -> Option<Option<LeafKind>> {
        self.ids.get(id).copied()
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.ids.keys().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_lines_and_toml() {
        let k = KnownLeaves::parse_lines("PutOne\ncondition: IsIn # verify\n\n", "l.txt").unwrap();
        assert_eq!(k.kind_of("PutOne"), Some(None));
        assert_eq!(k.kind_of("IsIn"), Some(Some(LeafKind::Condition)));
        assert_eq!(k.kind_of("Other"), None);
        let t =
            KnownLeaves::parse_toml("actions = [\"A\"]\n[conditions]\nC = \"is it\"\n", "l.toml")
                .unwrap();
        assert_eq!(t.kind_of("A"), Some(Some(LeafKind::Action)));
        assert_eq!(t.kind_of("C"), Some(Some(LeafKind::Condition)));
        assert!(KnownLeaves::parse_toml("action = []", "l.toml").is_err());
        assert!(KnownLeaves::parse_lines("has space", "l.txt").is_err());
    }
}
