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

/// The default bound on one value's string: 16 MiB.
pub const MAX_VALUE_BYTES: usize = 16 << 20;
/// The default bound on a blackboard's strings together: 64 MiB.
pub const MAX_TOTAL_BYTES: usize = 64 << 20;

/// How large strings may grow. BT.CPP has no bound (docs/conformance.md); here a
/// tree or a script must not decide an allocation unchecked, so what would pass a
/// bound is refused before it is allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bounds {
    /// The longest string one value may be: a blackboard entry, or one a script builds.
    pub value_bytes: usize,
    /// The strings of a whole blackboard together, with the Loop queues read from
    /// it; also the strings one run of a script may build or copy in all.
    pub total_bytes: usize,
}

impl Default for Bounds {
    fn default() -> Self {
        Bounds {
            value_bytes: MAX_VALUE_BYTES,
            total_bytes: MAX_TOTAL_BYTES,
        }
    }
}

/// The variables a script reads and writes: a blackboard scope. A variable is
/// named by its index in the script's names (`names[name]` is its text), so an
/// implementation may resolve the names once and then index.
pub trait Vars {
    /// `None`: no such entry. `Some(None)`: the entry exists but holds nothing
    /// (declared by a port, or created by `:=` whose right side failed).
    fn get(&self, name: usize, names: &[String]) -> Option<Option<&Value>>;
    /// Creates an empty entry (`:=` on a new key).
    fn create(&mut self, name: usize, names: &[String]);
    /// Stores a value and bumps the entry's sequence number; refused (nothing
    /// stored) when the value would pass the [`Bounds`].
    fn put(&mut self, name: usize, names: &[String], value: Value) -> Result<(), String>;
    /// The entry's string converter (BT.CPP's `TypeInfo::converter`), which an
    /// assignment of a string to an entry that is empty or holds no string uses:
    /// `None` when the entry has none (one `:=` created), else `s` converted to
    /// the type a port gave the entry, or why it cannot be.
    fn convert(&self, _name: usize, _names: &[String], _s: &str) -> Option<Result<Value, String>> {
        None
    }
    /// Stores what [`Vars::convert`] gave: the value has the entry's type.
    fn put_converted(&mut self, name: usize, names: &[String], value: Value) -> Result<(), String> {
        self.put(name, names, value)
    }
    /// The bounds on the strings a script builds.
    fn bounds(&self) -> Bounds {
        Bounds::default()
    }
    /// Whether any scripting enum is registered (`registerScriptingEnum`).
    fn has_enums(&self) -> bool {
        false
    }
    /// A registered scripting enum's value.
    fn enum_value(&self, _name: &str) -> Option<i64> {
        None
    }
}

/// A parsed script.
#[derive(Debug, Clone)]
pub struct Script {
    source: String,
    program: parser::Program,
    /// It assigns (so running it may write the blackboard).
    writes: bool,
    /// `name OP number` (or `number OP name`), the shape of most pre-conditions,
    /// tested without the general evaluator.
    fast: Option<FastComparison>,
}

#[derive(Debug, Clone, Copy)]
struct FastComparison {
    name: usize,
    op: parser::CmpOp,
    number: f64,
    /// The name is on the left.
    name_first: bool,
}

impl FastComparison {
    fn of(p: &parser::Program) -> Option<FastComparison> {
        use parser::Expr;
        let [s] = p.statements.as_slice() else {
            return None;
        };
        let Expr::Compare { first, at, len: 1 } = p.exprs[*s as usize] else {
            return None;
        };
        let (op, second) = p.chain[at as usize];
        let number = |k: u32| match &p.exprs[k as usize] {
            Expr::Lit(Value::Real(r)) => Some(*r),
            Expr::Lit(v @ Value::Int(_)) => v.to_real().ok(),
            _ => None,
        };
        let name = |k: u32| match p.exprs[k as usize] {
            Expr::Name(n) => Some(n as usize),
            _ => None,
        };
        match (name(first), number(second), number(first), name(second)) {
            (Some(name), Some(number), _, _) => Some(FastComparison {
                name,
                op,
                number,
                name_first: true,
            }),
            (_, _, Some(number), Some(name)) => Some(FastComparison {
                name,
                op,
                number,
                name_first: false,
            }),
            _ => None,
        }
    }
}

impl Script {
    /// Parses `source` as BT.CPP does; an empty script is an error ("Empty Script").
    pub fn parse(source: &str) -> Result<Script, SyntaxError> {
        let program = parser::parse(source)?;
        let writes = program
            .exprs
            .iter()
            .any(|e| matches!(e, parser::Expr::Assign(..)));
        let fast = FastComparison::of(&program);
        Ok(Script {
            source: source.to_string(),
            program,
            writes,
            fast,
        })
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    /// Runs every statement; the value of the last one. An error carries BT.CPP's
    /// message for the statement that failed; what earlier statements wrote stays.
    pub fn run<V: Vars + ?Sized>(&self, vars: &mut V) -> Result<Value, String> {
        let bounds = vars.bounds();
        let mut ev = eval::Eval {
            prog: &self.program,
            vars,
            bounds,
            used: 0,
        };
        let mut last = None;
        for &s in &self.program.statements {
            last = ev.expr(s)?;
        }
        last.ok_or_else(|| "the script's value is an empty entry".to_string())
    }

    /// The truth of a `name OP number` script whose name holds a number, read
    /// in place; `None` for any other script or value (then [`Script::test`]).
    #[inline]
    pub fn quick_test<V: Vars + ?Sized>(&self, vars: &V) -> Option<bool> {
        let f = self.fast.as_ref()?;
        if vars.has_enums() {
            return None;
        }
        let v = vars.get(f.name, &self.program.names)??.as_real()?;
        let (a, b) = if f.name_first {
            (v, f.number)
        } else {
            (f.number, v)
        };
        Some(eval::holds(f.op, a, b))
    }

    /// Runs the script for its truth: `Any::cast<bool>()` of its value.
    pub fn test<V: Vars + ?Sized>(&self, vars: &mut V) -> Result<bool, String> {
        if let Some(holds) = self.quick_test(vars) {
            return Ok(holds);
        }
        if let [s] = self.program.statements.as_slice() {
            let ev = eval::Eval {
                prog: &self.program,
                vars,
                bounds: Bounds::default(),
                used: 0,
            };
            // A comparison of numbers (most pre-conditions) gives its truth directly.
            if let Some(holds) = ev.numeric_comparison(*s) {
                return Ok(holds);
            }
        }
        self.run(vars)?.to_bool()
    }

    /// Whether running it may write the blackboard.
    pub fn writes(&self) -> bool {
        self.writes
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
