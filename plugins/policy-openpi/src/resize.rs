//! The client-side image preparation of openpi (`image_tools.resize_with_pad`):
//! keep the aspect ratio, resize with PIL's bilinear filter, zero-pad to the
//! model's size, then channels first. PIL's bilinear is a triangle filter whose
//! support widens with the reduction (it averages when it shrinks), computed
//! separably in 22-bit fixed point, horizontal pass first; this is the same
//! arithmetic, so the bytes agree with PIL's.

const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Per output pixel: the first input pixel and the fixed-point weights.
fn coefficients(in_size: usize, out_size: usize) -> Vec<(usize, Vec<i64>)> {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = filterscale; // the bilinear filter's support is 1
    (0..out_size)
        .map(|xx| {
            let center = (xx as f64 + 0.5) * scale;
            let ss = 1.0 / filterscale;
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let n = xmax.saturating_sub(xmin);
            let w: Vec<f64> = (0..n)
                .map(|x| {
                    let t = ((x + xmin) as f64 - center + 0.5) * ss;
                    let t = t.abs();
                    if t < 1.0 {
                        1.0 - t
                    } else {
                        0.0
                    }
                })
                .collect();
            let total: f64 = w.iter().sum();
            let k = w
                .iter()
                .map(|&v| {
                    let v = if total != 0.0 { v / total } else { v };
                    let f = v * f64::from(1u32 << PRECISION_BITS);
                    if f < 0.0 {
                        (-0.5 + f) as i64
                    } else {
                        (0.5 + f) as i64
                    }
                })
                .collect();
            (xmin, k)
        })
        .collect()
}

fn clip8(ss: i64) -> u8 {
    (ss >> PRECISION_BITS).clamp(0, 255) as u8
}

/// One pass along rows (`horizontal`) or columns of an RGB image.
fn pass(src: &[u8], w: usize, h: usize, out_len: usize, horizontal: bool) -> Vec<u8> {
    let (in_len, lines) = if horizontal { (w, h) } else { (h, w) };
    let coeffs = coefficients(in_len, out_len);
    let (ow, oh) = if horizontal {
        (out_len, h)
    } else {
        (w, out_len)
    };
    let mut out = vec![0u8; ow * oh * 3];
    let half = 1i64 << (PRECISION_BITS - 1);
    for line in 0..lines {
        for (o, (start, k)) in coeffs.iter().enumerate() {
            for c in 0..3 {
                let mut ss = half;
                for (i, &kv) in k.iter().enumerate() {
                    let (x, y) = if horizontal {
                        (start + i, line)
                    } else {
                        (line, start + i)
                    };
                    ss += i64::from(src[(y * w + x) * 3 + c]) * kv;
                }
                let (x, y) = if horizontal { (o, line) } else { (line, o) };
                out[(y * ow + x) * 3 + c] = clip8(ss);
            }
        }
    }
    out
}

/// PIL's `Image.resize((out_w, out_h), BILINEAR)` of a row-major RGB image.
pub fn resize_bilinear(src: &[u8], w: usize, h: usize, out_w: usize, out_h: usize) -> Vec<u8> {
    let mut img = src.to_vec();
    let mut cur_w = w;
    if out_w != w {
        img = pass(&img, w, h, out_w, true);
        cur_w = out_w;
    }
    if out_h != h {
        img = pass(&img, cur_w, h, out_h, false);
    }
    img
}

/// `resize_with_pad(image, height, width)` of a row-major RGB image, returned
/// channels first ([3, height, width]), as openpi's ALOHA client sends it.
pub fn resize_with_pad_chw(src: &[u8], w: usize, h: usize, width: usize, height: usize) -> Vec<u8> {
    let hwc = if w == width && h == height {
        src.to_vec()
    } else {
        let ratio = (w as f64 / width as f64).max(h as f64 / height as f64);
        let rh = ((h as f64 / ratio) as usize).clamp(1, height);
        let rw = ((w as f64 / ratio) as usize).clamp(1, width);
        let resized = resize_bilinear(src, w, h, rw, rh);
        let pad_h = (height - rh) / 2;
        let pad_w = (width - rw) / 2;
        let mut out = vec![0u8; width * height * 3];
        for y in 0..rh {
            let from = y * rw * 3;
            let to = ((y + pad_h) * width + pad_w) * 3;
            out[to..to + rw * 3].copy_from_slice(&resized[from..from + rw * 3]);
        }
        out
    };
    let mut chw = vec![0u8; width * height * 3];
    for (i, px) in hwc.chunks_exact(3).enumerate() {
        for c in 0..3 {
            chw[c * width * height + i] = px[c];
        }
    }
    chw
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The test image the reference was made from (tests/pil_reference.py).
    fn pattern(w: usize, h: usize) -> Vec<u8> {
        let mut v = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    v.push(((x * 37 + y * 91 + c * 53 + (x * y) % 17) % 256) as u8);
                }
            }
        }
        v
    }

    /// Each case: PIL's output (`resize_with_pad` then CHW), made by the
    /// committed script with Pillow; ours must agree within one grey level.
    #[test]
    fn resize_with_pad_matches_pillow_within_one_grey_level() {
        let text = include_str!("../tests/pil_reference.json");
        let cases: serde_json::Value = serde_json::from_str(text).unwrap();
        for case in cases.as_array().unwrap() {
            let get = |k: &str| case[k].as_u64().unwrap() as usize;
            let (w, h, tw, th) = (get("w"), get("h"), get("width"), get("height"));
            let want: Vec<u8> = case["chw"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as u8)
                .collect();
            let got = resize_with_pad_chw(&pattern(w, h), w, h, tw, th);
            assert_eq!(got.len(), want.len());
            let worst = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (i16::from(*a) - i16::from(*b)).abs())
                .max()
                .unwrap();
            assert!(worst <= 1, "{w}×{h} → {tw}×{th}: off by {worst}");
        }
    }
}
