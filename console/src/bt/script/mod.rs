//! BehaviorTree.CPP 4.10's scripting language: the `code` of `Script` and
//! `ScriptCondition`, `Precondition`'s `if`, and the pre/post-condition
//! attributes. A script is parsed once, when the tree is loaded; running it walks
//! a flat expression arena and allocates only for string values.

mod eval;
mod lexer;
mod parser;
pub(crate) mod value;

pub use parser::{SyntaxError, MAX_DEPTH, MAX_NESTING};
pub use value::Value;

/// The variables a script reads and writes: a blackboard scope.
pub trait Vars {
    /// `None`: no such entry. `Some(None)`: the entry exists but holds nothing
    /// (declared by a port, or created by `:=` whose right side failed).
    fn get(&self, key: &str) -> Option<Option<&Value>>;
    /// Creates an empty entry (`:=` on a new key).
    fn create(&mut self, key: &str);
    /// Stores a value and bumps the entry's sequence number.
    fn put(&mut self, key: &str, value: Value);
    /// A registered scripting enum (`registerScriptingEnum`).
    fn enum_value(&self, _name: &str) -> Option<i64> {
        None
    }
}

/// A parsed script.
#[derive(Debug, Clone)]
pub struct Script {
    source: String,
    program: parser::Program,
}

impl Script {
    /// Parses `source` as BT.CPP does; an empty script is an error ("Empty Script").
    pub fn parse(source: &str) -> Result<Script, SyntaxError> {
        Ok(Script {
            source: source.to_string(),
            program: parser::parse(source)?,
        })
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    /// Runs every statement; the value of the last one. An error carries BT.CPP's
    /// message for the statement that failed; what earlier statements wrote stays.
    pub fn run(&self, vars: &mut dyn Vars) -> Result<Value, String> {
        let mut ev = eval::Eval {
            prog: &self.program,
            vars,
        };
        let mut last = None;
        for &s in &self.program.statements {
            last = ev.expr(s)?;
        }
        last.ok_or_else(|| "the script's value is an empty entry".to_string())
    }

    /// Runs the script for its truth: `Any::cast<bool>()` of its value.
    pub fn test(&self, vars: &mut dyn Vars) -> Result<bool, String> {
        self.run(vars)?.to_bool()
    }

    /// Names the script reads or writes, in first-use order.
    pub fn names(&self) -> &[String] {
        &self.program.names
    }

    /// The value when the script is one literal (`_skipIf="true"`, `code="3"`):
    /// known at load, for the horizon estimate.
    pub fn constant(&self) -> Option<&Value> {
        match self.program.statements.as_slice() {
            [s] => match &self.program.exprs[*s as usize] {
                parser::Expr::Lit(v) => Some(v),
                _ => None,
            },
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests;
