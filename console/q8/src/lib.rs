//! Q8_0 matrix products for the embedded planner's llama decoder
//! (`moa_console::llm::llama`), over any number of input rows at once.
//!
//! candle's CPU kernel computes each output element with its own pass over
//! the weight row (`vec_dot_q8_0_q8_0`, two f16 scale conversions through a
//! function call a block), so a product over 8 rows costs 8 single-row
//! products: reading a prompt or checking a drafted run of tokens gains
//! nothing from the weights being read once. Here a weight row is read once
//! from memory and dotted, from L1, with every input row.
//!
//! Every element is the same arithmetic in the same order as candle's AVX2
//! kernel (the input row quantized by candle's own `BlockQ8_0::from_float`;
//! per block the product of the two scales, the sign trick, `maddubs`,
//! `madd`, one FMA into eight lanes; the lanes summed as candle sums them),
//! so the results are the same bits: quantized activations make a last-bit
//! difference grow, which greedy decoding would show.
//!
//! Its own crate so that it is built optimised in the dev profile (intrinsics
//! are function calls at opt-level 0) while the console is not.

use candle_core::quantized::k_quants::{BlockQ8_0, GgmlType};

/// Bytes of a Q8_0 block: an f16 scale, 32 signed bytes.
pub const BLOCK_BYTES: usize = 34;
/// Values a block holds.
pub const BLOCK: usize = 32;

const _: () = assert!(std::mem::size_of::<BlockQ8_0>() == BLOCK_BYTES);

/// A Q8_0 matrix of `rows` rows of `cols` values, as GGUF stores it (row
/// after row, each a run of blocks).
pub struct Q8Matrix {
    bytes: Vec<u8>,
    rows: usize,
    cols: usize,
}

impl Q8Matrix {
    /// `None` where this CPU lacks AVX2, FMA or F16C (candle's kernel is
    /// then the one to use), or where `bytes` is not `rows` rows of `cols`
    /// values in whole blocks.
    pub fn new(bytes: Vec<u8>, rows: usize, cols: usize) -> Option<Q8Matrix> {
        if !supported() || cols == 0 || !cols.is_multiple_of(BLOCK) {
            return None;
        }
        if bytes.len() != rows.checked_mul(cols / BLOCK * BLOCK_BYTES)? {
            return None;
        }
        Some(Q8Matrix { bytes, rows, cols })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `lhs` (`m` rows of `cols` values) times this matrix transposed: `m`
    /// rows of `rows` values, row after row; `None` where `lhs` is not `m`
    /// rows of `cols` values. Spread over candle's thread pool.
    pub fn matmul(&self, lhs: &[f32], m: usize) -> Option<Vec<f32>> {
        if m.checked_mul(self.cols) != Some(lhs.len()) {
            return None;
        }
        let blocks = self.cols / BLOCK;
        let mut quantized = vec![BlockQ8_0::zeros(); m * blocks];
        for (row, q) in lhs
            .chunks_exact(self.cols)
            .zip(quantized.chunks_exact_mut(blocks))
        {
            BlockQ8_0::from_float(row, q);
        }
        // SAFETY: BlockQ8_0 is repr(C), 34 bytes with no padding (asserted above).
        let lhs_q: &[u8] = unsafe {
            std::slice::from_raw_parts(
                quantized.as_ptr() as *const u8,
                quantized.len() * BLOCK_BYTES,
            )
        };
        let mut out = vec![0f32; m * self.rows];
        let out_at = out.as_mut_ptr() as usize;
        let row_bytes = blocks * BLOCK_BYTES;
        let n = self.rows;
        let weights = self.bytes.as_ptr() as usize;
        let inputs = lhs_q.as_ptr() as usize;
        candle_core::utils::barrier_pool().execute_chunked(n, |range| {
            let mut j = range.start;
            while j < range.end {
                // Weight rows at a time: four for one input row (four
                // independent sums), two beside four input rows.
                let w = (range.end - j).min(if m >= 2 { 2 } else { 4 });
                let mut r = 0;
                while r < m {
                    let a = (m - r).min(4);
                    // SAFETY: `supported()` held when this matrix was made;
                    // rows j..j+w of the weights and r..r+a of the input are
                    // whole rows of `blocks` blocks; each (r, j) of `out` is
                    // written by the one worker that holds j, and `out`
                    // outlives the pool's call.
                    unsafe {
                        tile_at(
                            (weights as *const u8).add(j * row_bytes),
                            (inputs as *const u8).add(r * row_bytes),
                            (out_at as *mut f32).add(r * n + j),
                            (w, a),
                            row_bytes,
                            n,
                            blocks,
                        )
                    };
                    r += a;
                }
                j += w;
            }
        });
        Some(out)
    }
}

/// `tile` for `w` weight rows from `wp` and `a` input rows from `ap` (rows
/// `stride` bytes apart), written to `out` (input rows `n` values apart).
///
/// # Safety
/// As `tile`'s, and `out` holds `a` rows of `n` values from the tile's first.
#[allow(clippy::too_many_arguments)]
unsafe fn tile_at(
    wp: *const u8,
    ap: *const u8,
    out: *mut f32,
    (w, a): (usize, usize),
    stride: usize,
    n: usize,
    blocks: usize,
) {
    macro_rules! run {
        ($w:literal, $a:literal) => {{
            let ws: [*const u8; $w] = std::array::from_fn(|i| unsafe { wp.add(i * stride) });
            let as_: [*const u8; $a] = std::array::from_fn(|r| unsafe { ap.add(r * stride) });
            let sums = unsafe { tile::<$w, $a>(ws, as_, blocks) };
            for (i, col) in sums.iter().enumerate() {
                for (r, &v) in col.iter().enumerate() {
                    unsafe { *out.add(r * n + i) = v };
                }
            }
        }};
    }
    debug_assert!(w >= 1 && a >= 1 && (w <= 2 || a == 1) && w <= 4 && a <= 4);
    match (w, a) {
        (1, 1) => run!(1, 1),
        (2, 1) => run!(2, 1),
        (3, 1) => run!(3, 1),
        (4, 1) => run!(4, 1),
        (1, 2) => run!(1, 2),
        (2, 2) => run!(2, 2),
        (1, 3) => run!(1, 3),
        (2, 3) => run!(2, 3),
        (1, 4) => run!(1, 4),
        _ => run!(2, 4),
    }
}

/// Whether this CPU runs the kernel.
pub fn supported() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("f16c")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `W` weight rows' blocks dotted with `A` input rows', each of the `W * A`
/// sums candle's way (its own eight lanes, block after block, summed at the
/// end in candle's order): the weight block is loaded, its scale converted
/// and its signs taken once for all `A` input rows, and the sums are
/// independent chains the CPU overlaps.
///
/// # Safety
/// The CPU has AVX2, FMA and F16C; every pointer starts `blocks` blocks.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn tile<const W: usize, const A: usize>(
    w: [*const u8; W],
    a: [*const u8; A],
    blocks: usize,
) -> [[f32; A]; W] {
    use std::arch::x86_64::*;
    let ones = _mm256_set1_epi16(1);
    let mut acc = [[_mm256_setzero_ps(); A]; W];
    for b in 0..blocks {
        let at = b * BLOCK_BYTES;
        let mut da = [0f32; A];
        let mut y = [_mm256_setzero_si256(); A];
        for r in 0..A {
            unsafe {
                da[r] = scale(a[r].add(at));
                y[r] = _mm256_loadu_si256(a[r].add(at + 2) as *const __m256i);
            }
        }
        for i in 0..W {
            let (x, dw) = unsafe {
                (
                    _mm256_loadu_si256(w[i].add(at + 2) as *const __m256i),
                    scale(w[i].add(at)),
                )
            };
            let ax = _mm256_sign_epi8(x, x);
            for r in 0..A {
                let sy = _mm256_sign_epi8(y[r], x);
                let q = _mm256_cvtepi32_ps(_mm256_madd_epi16(ones, _mm256_maddubs_epi16(ax, sy)));
                acc[i][r] = _mm256_fmadd_ps(_mm256_set1_ps(dw * da[r]), q, acc[i][r]);
            }
        }
    }
    let mut out = [[0f32; A]; W];
    for i in 0..W {
        for r in 0..A {
            let v = acc[i][r];
            let res = _mm256_extractf128_ps(v, 1);
            let res = _mm_add_ps(res, _mm256_castps256_ps128(v));
            let res = _mm_add_ps(res, _mm_movehl_ps(res, res));
            let res = _mm_add_ss(res, _mm_movehdup_ps(res));
            out[i][r] = _mm_cvtss_f32(res);
        }
    }
    out
}

/// A block's f16 scale, as f32 (exactly: every f16 is an f32).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
#[inline]
unsafe fn scale(block: *const u8) -> f32 {
    use std::arch::x86_64::*;
    let bits = unsafe { std::ptr::read_unaligned(block as *const u16) };
    _mm_cvtss_f32(_mm_cvtph_ps(_mm_cvtsi32_si128(i32::from(bits))))
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn tile<const W: usize, const A: usize>(
    _: [*const u8; W],
    _: [*const u8; A],
    _: usize,
) -> [[f32; A]; W] {
    // Q8Matrix::new refuses CPUs without AVX2: never called.
    [[0.0; A]; W]
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::quantized::{GgmlDType, QMatMul, QTensor};
    use candle_core::{Device, Module, Tensor};

    /// Every output element is candle's bit for bit, for input row counts
    /// and weight row counts that leave every kind of tile and tail.
    #[test]
    fn products_are_candles_bit_for_bit() {
        if !supported() {
            return;
        }
        let cols = 96;
        for rows in [1usize, 3, 7, 12] {
            let w: Vec<f32> = (0..rows * cols)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) / 17.0)
                .collect();
            let w = Tensor::from_vec(w, (rows, cols), &Device::Cpu).unwrap();
            let q = QTensor::quantize(&w, GgmlDType::Q8_0).unwrap();
            let ours = Q8Matrix::new(q.data().unwrap().into_owned(), rows, cols).unwrap();
            let theirs = QMatMul::from_qtensor(q).unwrap();
            for m in [1usize, 2, 3, 4, 5, 9] {
                let x: Vec<f32> = (0..m * cols)
                    .map(|i| ((i * 53 % 89) as f32 - 44.0) / 9.0)
                    .collect();
                let want = theirs
                    .forward(&Tensor::from_vec(x.clone(), (m, cols), &Device::Cpu).unwrap())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap();
                assert_eq!(ours.matmul(&x, m).unwrap(), want, "{m} rows by {rows}");
            }
        }
    }

    #[test]
    fn a_misshapen_input_or_matrix_is_refused() {
        if !supported() {
            return;
        }
        assert!(
            Q8Matrix::new(vec![0; 34], 1, 40).is_none(),
            "not whole blocks"
        );
        assert!(Q8Matrix::new(vec![0; 33], 1, 32).is_none(), "short bytes");
        let m = Q8Matrix::new(vec![0; 68], 2, 32).unwrap();
        assert!(m.matmul(&[0.0; 31], 1).is_none());
        assert_eq!(m.matmul(&[0.0; 64], 2).unwrap().len(), 4);
    }
}
