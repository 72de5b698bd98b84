//! openpi's msgpack convention: a numpy array is a map whose keys are msgpack
//! *bin* (`__ndarray__`, `data`, `dtype`, `shape`); the server's decoder looks
//! for the bin key only, so str keys would reach the policy as a plain dict.

use rmpv::Value;

/// The element types this client sends and reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    U8,
    F32,
    F64,
}

impl Dtype {
    /// numpy's `dtype.str`.
    pub fn as_str(self) -> &'static str {
        match self {
            Dtype::U8 => "|u1",
            Dtype::F32 => "<f4",
            Dtype::F64 => "<f8",
        }
    }

    fn size(self) -> usize {
        match self {
            Dtype::U8 => 1,
            Dtype::F32 => 4,
            Dtype::F64 => 8,
        }
    }

    fn parse(s: &str) -> Option<Dtype> {
        Some(match s {
            "|u1" => Dtype::U8,
            "<f4" => Dtype::F32,
            "<f8" => Dtype::F64,
            _ => return None,
        })
    }
}

fn bin(s: &str) -> Value {
    Value::Binary(s.as_bytes().to_vec())
}

/// An ndarray of raw little-endian (C-order) bytes.
pub fn ndarray(dtype: Dtype, shape: &[usize], data: Vec<u8>) -> Value {
    Value::Map(vec![
        (bin("__ndarray__"), Value::Boolean(true)),
        (bin("data"), Value::Binary(data)),
        (bin("dtype"), Value::String(dtype.as_str().into())),
        (
            bin("shape"),
            Value::Array(shape.iter().map(|&n| Value::from(n as u64)).collect()),
        ),
    ])
}

pub fn f64_array(values: &[f64]) -> Value {
    let data = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    ndarray(Dtype::F64, &[values.len()], data)
}

pub fn encode(v: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    // Writing into a Vec cannot fail.
    let _ = rmpv::encode::write_value(&mut out, v);
    out
}

/// The most nesting a reply may have (a reply is a few maps deep).
const MAX_DEPTH: usize = 64;

pub fn decode(bytes: &[u8]) -> Result<Value, String> {
    let mut r = bytes;
    rmpv::decode::read_value_with_max_depth(&mut r, MAX_DEPTH)
        .map_err(|e| format!("the reply is not msgpack: {e}"))
}

/// A map entry by key, whether the key is str or bin.
pub fn get<'a>(map: &'a Value, key: &str) -> Option<&'a Value> {
    map.as_map()?.iter().find_map(|(k, v)| {
        let matches = match k {
            Value::String(s) => s.as_str() == Some(key),
            Value::Binary(b) => b.as_slice() == key.as_bytes(),
            _ => false,
        };
        matches.then_some(v)
    })
}

/// A decoded float array: its shape and values.
#[derive(Debug, Clone, PartialEq)]
pub struct Floats {
    pub shape: Vec<usize>,
    pub values: Vec<f64>,
}

/// Reads an ndarray of `<f4` or `<f8`, checking that the bytes match the shape.
pub fn floats(v: &Value) -> Result<Floats, String> {
    if !matches!(get(v, "__ndarray__"), Some(Value::Boolean(true))) {
        return Err("not an ndarray (no bin `__ndarray__` key)".into());
    }
    let dtype = get(v, "dtype")
        .and_then(Value::as_str)
        .ok_or("an ndarray without a dtype")?;
    let dtype = Dtype::parse(dtype)
        .filter(|d| *d != Dtype::U8)
        .ok_or_else(|| format!("dtype {dtype}: expected <f4 or <f8"))?;
    let shape: Vec<usize> = get(v, "shape")
        .and_then(Value::as_array)
        .ok_or("an ndarray without a shape")?
        .iter()
        .map(|n| n.as_u64().and_then(|n| usize::try_from(n).ok()))
        .collect::<Option<_>>()
        .ok_or("a shape that is not a list of sizes")?;
    let data = match get(v, "data") {
        Some(Value::Binary(b)) => b,
        _ => return Err("an ndarray without bin data".into()),
    };
    let count = shape
        .iter()
        .try_fold(1usize, |a, &n| a.checked_mul(n))
        .ok_or("a shape too large")?;
    if count.checked_mul(dtype.size()) != Some(data.len()) {
        return Err(format!(
            "shape {shape:?} of {} needs {} bytes, the data has {}",
            dtype.as_str(),
            count.saturating_mul(dtype.size()),
            data.len()
        ));
    }
    let values = match dtype {
        Dtype::F32 => data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
            .collect(),
        _ => data
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect(),
    };
    Ok(Floats { shape, values })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `msgpack_numpy.packb(np.arange(3, dtype=np.float32))`, byte for byte.
    #[test]
    fn an_f32_arange_packs_to_openpis_55_bytes() {
        let data = [0.0f32, 1.0, 2.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let got = encode(&ndarray(Dtype::F32, &[3], data));
        let mut want = vec![0x84, 0xc4, 0x0b];
        want.extend_from_slice(b"__ndarray__");
        want.push(0xc3);
        want.extend_from_slice(&[0xc4, 0x04]);
        want.extend_from_slice(b"data");
        want.extend_from_slice(&[0xc4, 0x0c]);
        want.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0x80, 0x3f, 0, 0, 0, 0x40]);
        want.extend_from_slice(&[0xc4, 0x05]);
        want.extend_from_slice(b"dtype");
        want.extend_from_slice(&[0xa3]);
        want.extend_from_slice(b"<f4");
        want.extend_from_slice(&[0xc4, 0x05]);
        want.extend_from_slice(b"shape");
        want.extend_from_slice(&[0x91, 0x03]);
        assert_eq!(want.len(), 55);
        assert_eq!(got, want);
        let back = floats(&decode(&got).unwrap()).unwrap();
        assert_eq!(back.shape, vec![3]);
        assert_eq!(back.values, vec![0.0, 1.0, 2.0]);
    }

    #[test]
    fn a_reply_whose_bytes_do_not_match_its_shape_is_refused() {
        let v = ndarray(Dtype::F64, &[50, 14], vec![0; 8]);
        let e = floats(&v).unwrap_err();
        assert_eq!(e, "shape [50, 14] of <f8 needs 5600 bytes, the data has 8");
        let huge = ndarray(Dtype::F64, &[usize::MAX, 2], vec![]);
        assert_eq!(floats(&huge).unwrap_err(), "a shape too large");
        assert!(decode(&[0x91; 200]).is_err(), "nesting is bounded");
    }
}
