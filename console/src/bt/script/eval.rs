//! Evaluation with BT.CPP 4.10's rules (`scripting/operators.hpp`): both sides of
//! every operator are evaluated (no short-circuit), numbers compute as reals,
//! strings convert to numbers where BT.CPP converts them, and an entry keeps the
//! type of its first value.

use super::parser::{AssignOp, BinOp, CmpOp, Expr, Program, UnOp};
use super::value::Value;
use super::Vars;

/// BT.CPP's `IsSame` for reals: equal within float epsilon.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= f32::EPSILON as f64
}

fn not_init(side: &str, op: &str) -> String {
    format!("The {side} operand of the operator [{op}] is not initialized")
}

/// `StringToDouble`: `true`/`false`, a registered enum, else the string as a number.
fn string_to_real(v: &Value, vars: &dyn Vars) -> Result<f64, String> {
    if let Value::Str(s) = v {
        match s.as_str() {
            "true" => return Ok(1.0),
            "false" => return Ok(0.0),
            _ => {}
        }
        if let Some(e) = vars.enum_value(s) {
            return Ok(e as f64);
        }
    }
    v.to_real()
}

pub(crate) struct Eval<'p, 'v> {
    pub prog: &'p Program,
    pub vars: &'v mut dyn Vars,
}

type R = Result<Option<Value>, String>;

impl Eval<'_, '_> {
    /// An expression's value; `None` is an entry that exists but holds nothing.
    pub fn expr(&mut self, k: u32) -> R {
        match &self.prog.exprs[k as usize] {
            Expr::Lit(v) => Ok(Some(v.clone())),
            Expr::Name(n) => {
                let name = &self.prog.names[*n as usize];
                if let Some(e) = self.vars.enum_value(name) {
                    return Ok(Some(Value::Real(e as f64)));
                }
                match self.vars.get(name) {
                    None => Err(format!("Variable not found: {name}")),
                    Some(v) => Ok(v.cloned()),
                }
            }
            &Expr::Unary(op, a) => self.unary(op, a),
            &Expr::Binary(op, a, b) => self.binary(op, a, b),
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
            (Value::Str(x), Value::Str(y), BinOp::Plus | BinOp::Concat) => {
                Ok(Some(Value::Str(format!("{x}{y}"))))
            }
            (_, _, BinOp::Concat) => Ok(Some(Value::Str(format!("{l}{r}")))),
            _ => Err("Operation not permitted".into()),
        }
    }

    fn compare(&mut self, first: u32, at: u32, len: u32) -> R {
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
                    let a = string_to_real(lv, &*self.vars)?;
                    let b = string_to_real(rv, &*self.vars)?;
                    match op {
                        CmpOp::Eq => same(a, b),
                        CmpOp::Ne => !same(a, b),
                        CmpOp::Lt => a < b,
                        CmpOp::Gt => a > b,
                        CmpOp::Le => a <= b,
                        CmpOp::Ge => a >= b,
                    }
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
        let key = &self.prog.names[n as usize];
        // The entry is looked up (and created by `:=`) before the right side runs.
        if self.vars.get(key).is_none() {
            if op != AssignOp::Create {
                return Err(format!(
                    "The blackboard entry [{key}] doesn't exist, yet. If you want to create a new one, use the operator [:=] instead of [=]"
                ));
            }
            self.vars.create(key);
        }
        let value = self.expr(rhs)?;
        let key = &self.prog.names[n as usize];
        let Some(value) = value else {
            return Err(not_init("right", op.as_str()));
        };
        let dst = self.vars.get(key).flatten().cloned();
        let prefix = |dst: &Value| {
            format!(
                "Error assigning a value to entry [{key}] with type [{}]. ",
                dst.type_name()
            )
        };
        let stored = match op {
            AssignOp::Create | AssignOp::Existing => match dst {
                None => value,
                Some(dst) => match (&dst, &value) {
                    (Value::Str(_), Value::Str(_)) => value,
                    (d, Value::Str(_)) if d.is_number() => {
                        Value::Real(string_to_real(&value, &*self.vars)?)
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
                    Value::Str(s) => {
                        if op != AssignOp::Plus {
                            return Err("Operator not supported for strings".into());
                        }
                        Value::Str(format!("{dst}{s}"))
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
        self.vars.put(key, stored.clone());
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
