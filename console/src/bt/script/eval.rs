//! Evaluation with BT.CPP 4.10's rules (`scripting/operators.hpp`): both sides of
//! every operator are evaluated (no short-circuit), numbers compute as reals,
//! strings convert to numbers where BT.CPP converts them, and an entry keeps the
//! type of its first value.

use super::parser::{AssignOp, BinOp, CmpOp, Expr, Program, UnOp};
use super::value::{str_len, Value};
use super::{Bounds, Vars};

/// BT.CPP's `IsSame` for reals: equal within float epsilon.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= f32::EPSILON as f64
}

fn not_init(side: &str, op: &str) -> String {
    format!("The {side} operand of the operator [{op}] is not initialized")
}

/// `StringToDouble`: `true`/`false`, a registered enum, else the string as a number.
fn string_to_real<V: Vars + ?Sized>(v: &Value, vars: &V) -> Result<f64, String> {
    if let Value::Str(s) = v {
        match s.as_str() {
            "true" => return Ok(1.0),
            "false" => return Ok(0.0),
            _ => {}
        }
        if let Some(e) = vars.has_enums().then(|| vars.enum_value(s)).flatten() {
            return Ok(e as f64);
        }
    }
    v.to_real()
}

/// A comparison of two numbers; `==` within float epsilon.
#[inline]
pub(crate) fn holds(op: CmpOp, a: f64, b: f64) -> bool {
    match op {
        CmpOp::Eq => same(a, b),
        CmpOp::Ne => !same(a, b),
        CmpOp::Lt => a < b,
        CmpOp::Gt => a > b,
        CmpOp::Le => a <= b,
        CmpOp::Ge => a >= b,
    }
}

pub(crate) struct Eval<'p, 'v, V: Vars + ?Sized> {
    pub prog: &'p Program,
    pub vars: &'v mut V,
    pub bounds: Bounds,
    /// Bytes of the strings this run built or copied so far.
    pub used: usize,
}

fn text(v: &Value) -> std::borrow::Cow<'_, str> {
    match v {
        Value::Str(s) => std::borrow::Cow::Borrowed(s.as_str()),
        v => std::borrow::Cow::Owned(v.to_string()),
    }
}

type R = Result<Option<Value>, String>;

impl<V: Vars + ?Sized> Eval<'_, '_, V> {
    /// Counts a string of `len` bytes that the run is about to build or copy:
    /// refused before it is allocated when it would pass a bound.
    fn charge(&mut self, len: usize) -> Result<(), String> {
        if len > self.bounds.value_bytes {
            return Err(format!(
                "the string would be {len} bytes; a value holds at most {} bytes",
                self.bounds.value_bytes
            ));
        }
        self.used = self.used.saturating_add(len);
        if self.used > self.bounds.total_bytes {
            return Err(format!(
                "the script would build or copy {} bytes of strings in one run; the bound is {} bytes",
                self.used, self.bounds.total_bytes
            ));
        }
        Ok(())
    }

    /// `a .. b` as strings (numbers as BT.CPP writes them), its length checked first.
    fn concat(&mut self, a: &Value, b: &Value) -> Result<Value, String> {
        let (a, b) = (text(a), text(b));
        let len = a.len().saturating_add(b.len());
        self.charge(len)?;
        let mut s = String::with_capacity(len);
        s.push_str(&a);
        s.push_str(&b);
        Ok(Value::Str(s))
    }

    /// An expression's value; `None` is an entry that exists but holds nothing.
    pub fn expr(&mut self, k: u32) -> R {
        let prog = self.prog;
        match &prog.exprs[k as usize] {
            Expr::Lit(v) => {
                self.charge(str_len(Some(v)))?;
                Ok(Some(v.clone()))
            }
            Expr::Name(n) => {
                let names = &prog.names;
                if let Some(e) = self.enum_at(*n) {
                    return Ok(Some(Value::Real(e as f64)));
                }
                match self.vars.get(*n as usize, names) {
                    None => Err(format!("Variable not found: {}", names[*n as usize])),
                    Some(Some(Value::Str(s))) => {
                        let len = s.len();
                        self.charge(len)?;
                        Ok(self.vars.get(*n as usize, names).flatten().cloned())
                    }
                    Some(v) => Ok(v.cloned()),
                }
            }
            &Expr::Unary(op, a) => self.unary(op, a),
            &Expr::Binary(op, a, b) => {
                if let Some(v) = self.arithmetic(op, a, b) {
                    return Ok(Some(Value::Real(v)));
                }
                self.binary(op, a, b)
            }
            &Expr::Compare { first, at, len } => self.compare(first, at, len),
            &Expr::If(c, t, e) => {
                let v = self.expr(c)?;
                let truthy = match &v {
                    Some(Value::Str(s)) if !s.is_empty() => true,
                    Some(v) => v.to_real()? != 0.0,
                    None => return Err("Any::cast failed because it is empty".into()),
                };
                self.expr(if truthy { t } else { e })
            }
            &Expr::Assign(op, lhs, rhs) => self.assign(op, lhs, rhs),
        }
    }

    fn unary(&mut self, op: UnOp, a: u32) -> R {
        let v = match self.expr(a)? {
            Some(v @ (Value::Int(_) | Value::Real(_))) => v.to_real()?,
            Some(Value::Str(_)) => return Err("Invalid operator for std::string".into()),
            None => return Err("ExprUnaryArithmetic: undefined".into()),
        };
        Ok(Some(Value::Real(match op {
            UnOp::Negate => -v,
            UnOp::Complement => {
                if v > i64::MAX as f64 || v < i64::MIN as f64 {
                    return Err("Number out of range for bitwise operation".into());
                }
                !(v as i64) as f64
            }
            UnOp::Not => f64::from(u8::from(v == 0.0)),
        })))
    }

    /// Name `n` as a registered enum (enums come before variables in BT.CPP).
    #[inline]
    fn enum_at(&self, n: u32) -> Option<i64> {
        if !self.vars.has_enums() {
            return None;
        }
        self.vars.enum_value(&self.prog.names[n as usize])
    }

    /// A name or literal that holds a number, read in place (no clone): the
    /// common case of a pre-condition, evaluated without building values.
    #[inline]
    fn number_at(&self, k: u32) -> Option<f64> {
        let v = match &self.prog.exprs[k as usize] {
            Expr::Lit(v) => v,
            Expr::Name(n) => {
                if self.enum_at(*n).is_some() {
                    return None;
                }
                self.vars.get(*n as usize, &self.prog.names)??
            }
            _ => return None,
        };
        v.as_real()
    }

    /// `a OP b` when both sides are numbers or arithmetic on numbers (`n * 2 + 1`),
    /// computed as reals without building values, as `binary` would. `None`
    /// when anything else is involved: reading has no side effect, so `binary`
    /// then evaluates it in full. The parser bounds the depth.
    fn arithmetic(&self, op: BinOp, a: u32, b: u32) -> Option<f64> {
        if !matches!(op, BinOp::Plus | BinOp::Minus | BinOp::Times | BinOp::Div) {
            return None;
        }
        let side = |k: u32| match self.prog.exprs[k as usize] {
            Expr::Binary(op, a, b) => self.arithmetic(op, a, b),
            _ => self.number_at(k),
        };
        let (l, r) = (side(a)?, side(b)?);
        Some(match op {
            BinOp::Plus => l + r,
            BinOp::Minus => l - r,
            BinOp::Times => l * r,
            _ => l / r,
        })
    }

    fn binary(&mut self, op: BinOp, a: u32, b: u32) -> R {
        let l = self.expr(a)?;
        let r = self.expr(b)?;
        let l = l.ok_or_else(|| not_init("left", op.as_str()))?;
        let r = r.ok_or_else(|| not_init("right", op.as_str()))?;
        if l.is_number() && r.is_number() {
            let (lv, rv) = (l.to_real()?, r.to_real()?);
            let real = |v: f64| Ok(Some(Value::Real(v)));
            return match op {
                BinOp::Plus => real(lv + rv),
                BinOp::Minus => real(lv - rv),
                BinOp::Times => real(lv * rv),
                BinOp::Div => real(lv / rv),
                BinOp::BitAnd | BinOp::BitOr | BinOp::BitXor => {
                    let bad = |_| {
                        "Binary operators are not allowed if one of the operands is not an integer"
                            .to_string()
                    };
                    let (li, ri) = (l.to_int().map_err(bad)?, r.to_int().map_err(bad)?);
                    real(match op {
                        BinOp::BitAnd => li & ri,
                        BinOp::BitOr => li | ri,
                        _ => li ^ ri,
                    } as f64)
                }
                BinOp::And | BinOp::Or => {
                    let bad = |_| {
                        "Logic operators are not allowed if one of the operands is not castable to bool"
                            .to_string()
                    };
                    let (lb, rb) = (l.to_bool().map_err(bad)?, r.to_bool().map_err(bad)?);
                    let v = if op == BinOp::And { lb && rb } else { lb || rb };
                    real(f64::from(u8::from(v)))
                }
                BinOp::Concat => Err("Operation not permitted".into()),
            };
        }
        match (&l, &r, op) {
            (Value::Str(_), Value::Str(_), BinOp::Plus) | (_, _, BinOp::Concat) => {
                self.concat(&l, &r).map(Some)
            }
            _ => Err("Operation not permitted".into()),
        }
    }

    /// `a OP b` of two numbers (names or literals), when expression `k` is one.
    #[inline]
    pub fn numeric_comparison(&self, k: u32) -> Option<bool> {
        let Expr::Compare { first, at, len: 1 } = self.prog.exprs[k as usize] else {
            return None;
        };
        let (op, b) = self.prog.chain[at as usize];
        Some(holds(op, self.number_at(first)?, self.number_at(b)?))
    }

    fn compare(&mut self, first: u32, at: u32, len: u32) -> R {
        if len == 1 {
            let (op, k) = self.prog.chain[at as usize];
            if let (Some(a), Some(b)) = (self.number_at(first), self.number_at(k)) {
                return Ok(Some(Value::Real(f64::from(u8::from(holds(op, a, b))))));
            }
        }
        let mut l = self.expr(first)?;
        for &(op, k) in &self.prog.chain[at as usize..(at + len) as usize] {
            let r = self.expr(k)?;
            let (lv, rv) = match (&l, &r) {
                (None, _) => return Err(not_init("left", op.as_str())),
                (_, None) => return Err(not_init("right", op.as_str())),
                (Some(a), Some(b)) => (a, b),
            };
            let holds = match (lv, rv) {
                (Value::Str(a), Value::Str(b)) => match op {
                    CmpOp::Eq => a == b,
                    CmpOp::Ne => a != b,
                    CmpOp::Lt => a < b,
                    CmpOp::Gt => a > b,
                    CmpOp::Le => a <= b,
                    CmpOp::Ge => a >= b,
                },
                _ => {
                    let a = string_to_real(lv, self.vars)?;
                    let b = string_to_real(rv, self.vars)?;
                    holds(op, a, b)
                }
            };
            if !holds {
                return Ok(Some(Value::Real(0.0)));
            }
            l = r;
        }
        Ok(Some(Value::Real(1.0)))
    }

    fn assign(&mut self, op: AssignOp, lhs: u32, rhs: u32) -> R {
        let Expr::Name(n) = self.prog.exprs[lhs as usize] else {
            return Err("Assignment left operand not a blackboard entry".into());
        };
        let (n, names) = (n as usize, &self.prog.names);
        let key = &names[n];
        // The entry is looked up (and created by `:=`) before the right side runs.
        if self.vars.get(n, names).is_none() {
            if op != AssignOp::Create {
                return Err(format!(
                    "The blackboard entry [{key}] doesn't exist, yet. If you want to create a new one, use the operator [:=] instead of [=]"
                ));
            }
            self.vars.create(n, names);
        }
        let value = self.expr(rhs)?;
        let (names, key) = (&self.prog.names, &self.prog.names[n]);
        let Some(value) = value else {
            return Err(not_init("right", op.as_str()));
        };
        // Only `+=` reads a string entry's text; the rest its type, so no copy.
        let dst = match self.vars.get(n, names).flatten() {
            Some(Value::Str(s)) if op == AssignOp::Plus => {
                let len = s.len();
                self.charge(len)?;
                self.vars.get(n, names).flatten().cloned()
            }
            Some(Value::Str(_)) => Some(Value::Str(String::new())),
            other => other.cloned(),
        };
        let prefix = |dst: &Value| {
            format!(
                "Error assigning a value to entry [{key}] with type [{}]. ",
                dst.type_name()
            )
        };
        // A string onto an entry that is empty or holds no string goes through the
        // entry's converter when a port typed it (an empty untyped entry takes
        // any first value).
        let converted = match (op, &dst, &value) {
            (
                AssignOp::Create | AssignOp::Existing,
                None | Some(Value::Int(_) | Value::Real(_)),
                Value::Str(s),
            ) => self.vars.convert(n, names, s),
            _ => None,
        };
        if let Some(v) = converted {
            let v = v?;
            self.vars.put_converted(n, names, v.clone())?;
            return Ok(Some(v));
        }
        let stored = match op {
            AssignOp::Create | AssignOp::Existing => match dst {
                None => value,
                Some(dst) => match (&dst, &value) {
                    (Value::Str(_), Value::Str(_)) => value,
                    (d, Value::Str(_)) if d.is_number() => {
                        Value::Real(string_to_real(&value, self.vars)?)
                    }
                    (_, Value::Str(_)) => {
                        return Err(format!(
                            "{}The right operand is a string, can't convert to {}",
                            prefix(&dst),
                            dst.type_name()
                        ))
                    }
                    _ => copy_into(&value, &dst).map_err(|_| {
                        format!(
                            "{}The right operand has type [{}] and can't be converted to [{}]",
                            prefix(&dst),
                            value.type_name(),
                            dst.type_name()
                        )
                    })?,
                },
            },
            _ => {
                let Some(dst) = dst else {
                    return Err(not_init("left", op.as_str()));
                };
                let temp = match &value {
                    Value::Str(_) => {
                        if op != AssignOp::Plus {
                            return Err("Operator not supported for strings".into());
                        }
                        self.concat(&dst, &value)?
                    }
                    _ => {
                        if !dst.is_number() {
                            return Err(
                                "This Assignment operator can't be used with a non-numeric type"
                                    .into(),
                            );
                        }
                        let (lv, rv) = (dst.to_real()?, value.to_real()?);
                        Value::Real(match op {
                            AssignOp::Plus => lv + rv,
                            AssignOp::Minus => lv - rv,
                            AssignOp::Times => lv * rv,
                            _ => lv / rv,
                        })
                    }
                };
                copy_into(&temp, &dst)?
            }
        };
        self.charge(str_len(Some(&stored)))?;
        self.vars.put(n, names, stored.clone())?;
        Ok(Some(stored))
    }
}

/// `Any::copyInto`: a value takes the type already in the entry.
fn copy_into(value: &Value, dst: &Value) -> Result<Value, String> {
    match (value, dst) {
        (Value::Str(_), Value::Str(_))
        | (Value::Int(_), Value::Int(_))
        | (Value::Real(_), Value::Real(_)) => Ok(value.clone()),
        (_, Value::Int(_)) if value.is_number() => Ok(Value::Int(value.to_int()?)),
        (_, Value::Real(_)) if value.is_number() => Ok(Value::Real(value.to_real()?)),
        _ => Err("Any::copyInto fails".into()),
    }
}
