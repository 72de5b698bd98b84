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

/// The most values (map entries count twice, keys and values) a reply may
/// hold by default: an openpi reply is a few dozen; each costs some 40 bytes
/// decoded, so a frame of millions of tiny entries cannot take the memory.
pub const MAX_ITEMS: usize = 65_536;

/// Decodes a reply of at most `max_items` values, counted before anything is
/// allocated for them.
pub fn decode(bytes: &[u8], max_items: usize) -> Result<Value, String> {
    count_items(bytes, max_items)?;
    let mut r = bytes;
    rmpv::decode::read_value_with_max_depth(&mut r, MAX_DEPTH)
        .map_err(|e| format!("the reply is not msgpack: {e}"))
}

/// Walks the msgpack structure without building it: the values it holds, or
/// an error when they are more than `max` or a length runs past the bytes.
pub fn count_items(bytes: &[u8], max: usize) -> Result<usize, String> {
    let over = || format!("the reply holds more than {max} values (max_reply_items)");
    let short = || "the reply is not msgpack: a length runs past its end".to_string();
    let (mut at, mut items) = (0usize, 0usize);
    // Values still to read at this position.
    let mut pending: u64 = 1;
    let uint = |at: usize, n: usize| -> Option<u64> {
        let b = bytes.get(at..at + n)?;
        Some(b.iter().fold(0u64, |acc, &x| (acc << 8) | u64::from(x)))
    };
    while pending > 0 {
        pending -= 1;
        items += 1;
        if items > max {
            return Err(over());
        }
        let m = *bytes.get(at).ok_or_else(short)?;
        at += 1;
        // (bytes of payload to skip, values that follow)
        let (skip, follow): (u64, u64) = match m {
            0x00..=0x7f | 0xe0..=0xff | 0xc0 | 0xc2 | 0xc3 => (0, 0),
            0x80..=0x8f => (0, 2 * u64::from(m & 0x0f)),
            0x90..=0x9f => (0, u64::from(m & 0x0f)),
            0xa0..=0xbf => (u64::from(m & 0x1f), 0),
            0xc4 | 0xd9 => (uint(at, 1).ok_or_else(short)? + 1, 0),
            0xc5 | 0xda => (uint(at, 2).ok_or_else(short)? + 2, 0),
            0xc6 | 0xdb => (uint(at, 4).ok_or_else(short)? + 4, 0),
            0xc7 => (uint(at, 1).ok_or_else(short)? + 2, 0),
            0xc8 => (uint(at, 2).ok_or_else(short)? + 3, 0),
            0xc9 => (uint(at, 4).ok_or_else(short)? + 5, 0),
            0xca | 0xce | 0xd2 => (4, 0),
            0xcb | 0xcf | 0xd3 => (8, 0),
            0xcc | 0xd0 => (1, 0),
            0xcd | 0xd1 => (2, 0),
            0xd4 => (2, 0),
            0xd5 => (3, 0),
            0xd6 => (5, 0),
            0xd7 => (9, 0),
            0xd8 => (17, 0),
            0xdc => (2, uint(at, 2).ok_or_else(short)?),
            0xdd => (4, uint(at, 4).ok_or_else(short)?),
            0xde => (2, 2 * uint(at, 2).ok_or_else(short)?),
            0xdf => (4, 2 * uint(at, 4).ok_or_else(short)?),
            0xc1 => return Err("the reply is not msgpack: marker 0xc1".into()),
        };
        at = usize::try_from(skip)
            .ok()
            .and_then(|s| at.checked_add(s))
            .filter(|&a| a <= bytes.len())
            .ok_or_else(short)?;
        // Every value takes at least a byte: more than are left is a lie.
        pending = pending.checked_add(follow).ok_or_else(over)?;
        if pending > (bytes.len() - at) as u64 {
            return Err(if pending as usize > max {
                over()
            } else {
                short()
            });
        }
    }
    Ok(items)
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
        let back = floats(&decode(&got, MAX_ITEMS).unwrap()).unwrap();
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
        assert!(
            decode(&[0x91; 200], MAX_ITEMS).is_err(),
            "nesting is bounded"
        );
        // A map of many tiny entries is refused before it is built.
        let mut big = vec![0xdf];
        big.extend(1_000_000u32.to_be_bytes());
        big.extend(std::iter::repeat_n(0x01u8, 2_000_000));
        let e = decode(&big, MAX_ITEMS).unwrap_err();
        assert!(e.contains("more than 65536 values"), "{e}");
        // A header that claims more than the bytes hold is no reason to allocate.
        let mut lie = vec![0xdd];
        lie.extend(u32::MAX.to_be_bytes());
        assert!(decode(&lie, usize::MAX).is_err());
        // The map, its four keys and values, and the one entry of its shape.
        assert_eq!(
            count_items(&encode(&f64_array(&[1.0, 2.0])), 100).unwrap(),
            10
        );
    }
}
