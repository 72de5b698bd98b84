//! Names in a session file stay printable: they end up in error lines, event
//! streams and the terminal.

use crate::text::printable;

/// Fields whose value names something the console refers to (and echoes).
const NAME_FIELDS: [&str; 7] = [
    "name",
    "plugin",
    "model",
    "default_policy",
    "default_checker",
    "policy",
    "checker",
];

/// Every key, and every value that is a name, free of control characters: they
/// end up in error lines, event streams and the terminal.
pub(super) fn names_printable(v: &toml::Value, path: &str) -> Result<(), String> {
    let bad = |s: &str| s.chars().any(crate::text::is_unsafe_char);
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let here = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                if bad(k) {
                    return Err(format!(
                        "the key \"{}\" has a control character; names are printable",
                        printable(&here)
                    ));
                }
                if let (true, toml::Value::String(s)) = (NAME_FIELDS.contains(&k.as_str()), v) {
                    if bad(s) {
                        return Err(format!(
                            "{here} = \"{}\": a name has no control characters",
                            printable(s)
                        ));
                    }
                }
                names_printable(v, &here)?;
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                names_printable(v, &format!("{path}[{i}]"))?;
            }
        }
        // TOML has nan and inf; JSON (what a plugin is given) has neither, and
        // no setting means them.
        toml::Value::Float(f) if !f.is_finite() => {
            return Err(format!(
                "{} = {f}: a number must be finite",
                printable(path)
            ))
        }
        _ => {}
    }
    Ok(())
}
