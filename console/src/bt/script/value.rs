//! What a blackboard entry holds and how BT.CPP's `Any` converts it: integers,
//! reals and strings, with the checked casts of `safe_any.hpp` / `convert_impl.hpp`.

use std::fmt;

/// A blackboard value. Scripts make integers only from integer literals; every
/// arithmetic, comparison and logic result is a real, as in BT.CPP.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Int(i64),
    Real(f64),
    Str(String),
}

/// The largest integer a double holds exactly (BT.CPP's `checkTruncation`).
const MAX_EXACT: i64 = (1i64 << f64::MANTISSA_DIGITS) - 1;

impl Value {
    pub fn is_number(&self) -> bool {
        matches!(self, Value::Int(_) | Value::Real(_))
    }

    /// The type name BT.CPP's messages show.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Int(_) => "int64_t",
            Value::Real(_) => "double",
            Value::Str(_) => "std::string",
        }
    }

    /// A number as `to_real` reads it, without its errors: `None` for a string
    /// and an integer beyond a double's exact range.
    #[inline]
    pub(crate) fn as_real(&self) -> Option<f64> {
        match self {
            Value::Real(v) => Some(*v),
            Value::Int(v) if v.unsigned_abs() <= MAX_EXACT as u64 => Some(*v as f64),
            _ => None,
        }
    }

    /// `Any::cast<double>()`.
    pub fn to_real(&self) -> Result<f64, String> {
        match self {
            Value::Real(v) => Ok(*v),
            Value::Int(v) => {
                if v.unsigned_abs() > MAX_EXACT as u64 {
                    Err(format!(
                        "Loss of precision when converting a large integer number to floating point:{v}"
                    ))
                } else {
                    Ok(*v as f64)
                }
            }
            Value::Str(s) => {
                real_prefix(s).ok_or_else(|| "Any failed string to number conversion".into())
            }
        }
    }

    /// `Any::cast<int64_t>()`.
    pub fn to_int(&self) -> Result<i64, String> {
        match self {
            Value::Int(v) => Ok(*v),
            Value::Real(v) => real_to_int(*v),
            Value::Str(s) => {
                int_prefix(s).ok_or_else(|| "Any failed string to number conversion".into())
            }
        }
    }

    /// `Any::cast<bool>()`: a real is true when non-zero, an integer must be 0 or 1,
    /// a string never converts.
    pub fn to_bool(&self) -> Result<bool, String> {
        match self {
            Value::Real(v) => Ok(*v != 0.0),
            Value::Int(0) => Ok(false),
            Value::Int(1) => Ok(true),
            Value::Int(_) => Err("Implicit casting to bool is not allowed".into()),
            Value::Str(_) => Err(
                "[Any::convert]: no known safe conversion between [std::string] and [bool]".into(),
            ),
        }
    }
}

/// `Any::cast<std::string>()`: reals as `std::to_string` writes them (`%f`).
impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Int(v) => write!(f, "{v}"),
            Value::Real(v) => write_real(f, *v),
            Value::Str(s) => f.write_str(s),
        }
    }
}

fn write_real(f: &mut fmt::Formatter<'_>, v: f64) -> fmt::Result {
    if v.is_nan() {
        f.write_str(if v.is_sign_negative() { "-nan" } else { "nan" })
    } else if v.is_infinite() {
        f.write_str(if v < 0.0 { "-inf" } else { "inf" })
    } else {
        write!(f, "{v:.6}")
    }
}

/// The bytes of a value's string; a number's are not counted (it holds none).
pub(crate) fn str_len(v: Option<&Value>) -> usize {
    match v {
        Some(Value::Str(s)) => s.len(),
        _ => 0,
    }
}

pub(crate) fn real_to_int(v: f64) -> Result<i64, String> {
    // i64::MAX as f64 rounds up to 2^63, so the upper bound is half-open.
    if v.is_nan() || v >= i64::MAX as f64 || v < i64::MIN as f64 || v != v.round_ties_even() {
        Err("Invalid floating point to integer conversion".into())
    } else {
        Ok(v as i64)
    }
}

/// `std::from_chars<double>`: the longest prefix that is a number (no leading `+`
/// or space), `inf`, `infinity` and `nan` in any case.
pub(crate) fn real_prefix(s: &str) -> Option<f64> {
    let b = s.as_bytes();
    let mut i = usize::from(b.first() == Some(&b'-'));
    let rest = &s[i..];
    for word in ["infinity", "inf", "nan"] {
        // Bytes, not a str slice: `rest` may hold a multi-byte character there.
        let head = rest.as_bytes().get(..word.len());
        if head.is_some_and(|h| h.eq_ignore_ascii_case(word.as_bytes())) {
            let v = if word == "nan" {
                f64::NAN
            } else {
                f64::INFINITY
            };
            return Some(if i == 1 { -v } else { v });
        }
    }
    let digits = |i: &mut usize| {
        let start = *i;
        while *i < b.len() && b[*i].is_ascii_digit() {
            *i += 1;
        }
        *i - start
    };
    let mut mantissa = digits(&mut i);
    if i < b.len() && b[i] == b'.' {
        let mut j = i + 1;
        let frac = digits(&mut j);
        if mantissa + frac > 0 {
            mantissa += frac;
            i = j;
        }
    }
    if mantissa == 0 {
        return None;
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        let mut j = i + 1;
        if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
            j += 1;
        }
        if digits(&mut j) > 0 {
            i = j;
        }
    }
    s[..i].parse().ok()
}

/// `std::from_chars<int64_t>`: an optional `-` and the longest run of digits;
/// out of range is an error.
pub(crate) fn int_prefix(s: &str) -> Option<i64> {
    let b = s.as_bytes();
    let start = usize::from(b.first() == Some(&b'-'));
    let end = start + b[start..].iter().take_while(|c| c.is_ascii_digit()).count();
    if end == start {
        return None;
    }
    s[..end].parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_follow_btcpp_any() {
        assert_eq!(Value::Real(6.0).to_string(), "6.000000");
        assert_eq!(Value::Int(-3).to_string(), "-3");
        assert_eq!(
            Value::Real(1.5).to_int(),
            Err("Invalid floating point to integer conversion".into())
        );
        assert_eq!(Value::Real(4.0).to_int(), Ok(4));
        assert_eq!(Value::Str("12abc".into()).to_real(), Ok(12.0));
        assert!(Value::Str("+1".into()).to_real().is_err());
        assert!(Value::Str(" 1".into()).to_real().is_err());
        assert_eq!(Value::Str("1e3x".into()).to_real(), Ok(1000.0));
        assert_eq!(Value::Str("5.".into()).to_real(), Ok(5.0));
        assert_eq!(Value::Str("-7.9".into()).to_int(), Ok(-7));
        assert!(Value::Int(2).to_bool().is_err());
        assert_eq!(Value::Real(0.5).to_bool(), Ok(true));
        assert!(Value::Str("true".into()).to_bool().is_err());
    }

    /// A multi-byte character where "inf" or "nan" would end (found by the
    /// script property test: `0<'0a|~éaé'`) is no number, and no panic.
    #[test]
    fn a_string_with_multi_byte_characters_is_no_number_and_no_panic() {
        for s in ["~éaé", "né", "-iné", "infé", "é", "-"] {
            let _ = real_prefix(s);
        }
        assert!(Value::Str("naé".into()).to_real().is_err());
        assert_eq!(Value::Str("infé".into()).to_real(), Ok(f64::INFINITY));
    }
}
