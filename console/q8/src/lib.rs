//! The embedded planner's kernels (`moa_console::llm::llama`): Q8_0 matrix
//! products over any number of input rows at once, and attention over a KV
//! cache ([`attention`]). Each gives the same bits on every CPU: the planner's
//! reply must not depend on the machine it runs on.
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
//! difference grow, which greedy decoding would show. candle itself does not
//! keep to that kernel on every CPU: where the CPU has AVX-512 VNNI or
//! AVX-VNNI, candle 0.11 multiplies a Q8_0 matrix whose rows are a multiple
//! of 256 values by another kernel (`repack_x86`, the input quantized to
//! Q8_K), which gives other values; `MISTRALRS_FORCE_AVX2=1` keeps it to
//! `vec_dot_q8_0_q8_0`. This crate dispatches to nothing wider than AVX2.
//!
//! Two paths, one result: AVX2 (with FMA and F16C) where the CPU has it, and
//! a portable one, the same operations lane by lane in plain Rust, where it
//! has not, or where `MOA_Q8_PORTABLE=1` forces it (the tests compare the
//! two bit for bit). See [`kernels`].
//!
//! Its own crate so that it is built optimised in the dev profile (intrinsics
//! are function calls at opt-level 0) while the console is not.

pub mod attention;

use candle_core::quantized::k_quants::{BlockQ8_0, GgmlType};
use std::sync::OnceLock;

/// Bytes of a Q8_0 block: an f16 scale, 32 signed bytes.
pub const BLOCK_BYTES: usize = 34;
/// Values a block holds.
pub const BLOCK: usize = 32;

const _: () = assert!(std::mem::size_of::<BlockQ8_0>() == BLOCK_BYTES);

/// Which of the two paths this process runs; both give the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernels {
    /// AVX2, FMA and F16C intrinsics (never AVX-512: every x86-64 CPU since
    /// 2013-2015 runs this path).
    Avx2,
    /// Plain Rust, lane by lane: CPUs without AVX2, other architectures, or
    /// `MOA_Q8_PORTABLE=1`.
    Portable,
}

/// The path this process runs, chosen once: AVX2 where the CPU has AVX2, FMA
/// and F16C, unless the environment sets `MOA_Q8_PORTABLE=1` (what a test
/// sets to run the path a CPU without AVX2 would run).
pub fn kernels() -> Kernels {
    static CHOSEN: OnceLock<Kernels> = OnceLock::new();
    *CHOSEN.get_or_init(|| {
        let forced = std::env::var_os("MOA_Q8_PORTABLE").is_some_and(|v| v == "1");
        if !forced && has_avx2() {
            Kernels::Avx2
        } else {
            Kernels::Portable
        }
    })
}

fn has_avx2() -> bool {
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

/// A Q8_0 matrix of `rows` rows of `cols` values, as GGUF stores it (row
/// after row, each a run of blocks).
pub struct Q8Matrix {
    bytes: Vec<u8>,
    rows: usize,
    cols: usize,
}

impl Q8Matrix {
    /// `None` where `bytes` is not `rows` rows of `cols` values in whole
    /// blocks.
    pub fn new(bytes: Vec<u8>, rows: usize, cols: usize) -> Option<Q8Matrix> {
        if cols == 0 || !cols.is_multiple_of(BLOCK) {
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
        self.matmul_with(kernels(), lhs, m)
    }

    fn matmul_with(&self, kernels: Kernels, lhs: &[f32], m: usize) -> Option<Vec<f32>> {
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
                    // SAFETY: `kernels` is Avx2 only where the CPU has it;
                    // rows j..j+w of the weights and r..r+a of the input are
                    // whole rows of `blocks` blocks; each (r, j) of `out` is
                    // written by the one worker that holds j, and `out`
                    // outlives the pool's call.
                    unsafe {
                        tile_at(
                            kernels,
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
    kernels: Kernels,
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
            let sums = match kernels {
                Kernels::Avx2 => unsafe { tile::<$w, $a>(ws, as_, blocks) },
                Kernels::Portable => unsafe { tile_portable::<$w, $a>(ws, as_, blocks) },
            };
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
    unreachable!("kernels() is Portable off x86-64")
}

/// `tile`'s arithmetic in plain Rust, operation for operation: per block and
/// lane (four bytes), `|x|` times `y` with `x`'s sign (`sign_epi8`, whose
/// negation wraps), pairs summed to 16 bits with saturation (`maddubs`), the
/// two pairs to 32 (`madd`), converted exactly, one fused multiply-add into
/// the lane; the eight lanes summed in `tile`'s order. The same bits on every
/// CPU (`mul_add` is IEEE's fused multiply-add everywhere).
///
/// # Safety
/// Every pointer starts `blocks` blocks.
unsafe fn tile_portable<const W: usize, const A: usize>(
    w: [*const u8; W],
    a: [*const u8; A],
    blocks: usize,
) -> [[f32; A]; W] {
    let mut acc = [[[0f32; 8]; A]; W];
    for b in 0..blocks {
        let at = b * BLOCK_BYTES;
        let block = |p: *const u8| -> (f32, &[i8]) {
            // SAFETY: `p` starts a block of 34 bytes (the caller's contract).
            unsafe {
                let bits = std::ptr::read_unaligned(p.add(at) as *const u16);
                (
                    f16_to_f32(bits),
                    std::slice::from_raw_parts(p.add(at + 2) as *const i8, BLOCK),
                )
            }
        };
        let ys: [(f32, &[i8]); A] = std::array::from_fn(|r| block(a[r]));
        for i in 0..W {
            let (dw, x) = block(w[i]);
            for (r, &(da, y)) in ys.iter().enumerate() {
                let d = dw * da;
                for (lane, acc) in acc[i][r].iter_mut().enumerate() {
                    let q = lane_sum(&x[lane * 4..lane * 4 + 4], &y[lane * 4..lane * 4 + 4]);
                    *acc = d.mul_add(q as f32, *acc);
                }
            }
        }
    }
    let mut out = [[0f32; A]; W];
    for i in 0..W {
        for r in 0..A {
            let l = acc[i][r];
            out[i][r] = ((l[0] + l[4]) + (l[2] + l[6])) + ((l[1] + l[5]) + (l[3] + l[7]));
        }
    }
    out
}

/// One 32-bit lane of `madd(1, maddubs(sign(x, x), sign(y, x)))`: four bytes.
#[inline(always)]
fn lane_sum(x: &[i8], y: &[i8]) -> i32 {
    // sign_epi8(x, x) read as unsigned by maddubs: |x| (128 for -128);
    // sign_epi8(y, x): y, -y or 0 by x's sign, the negation wrapping
    // (-(-128) is -128).
    let prod =
        |k: usize| i32::from(x[k].unsigned_abs()) * i32::from(y[k].wrapping_mul(x[k].signum()));
    let pair = |k: usize| (prod(k) + prod(k + 1)).clamp(i32::from(i16::MIN), i32::from(i16::MAX));
    pair(0) + pair(2)
}

/// An IEEE half-precision value's bits as the f32 of the same value (every
/// f16 is one, subnormals included): what F16C's `vcvtph2ps` gives.
pub fn f16_to_f32(bits: u16) -> f32 {
    let sign = u32::from(bits >> 15) << 31;
    let exp = u32::from((bits >> 10) & 0x1f);
    let man = u32::from(bits & 0x3ff);
    let magnitude = match (exp, man) {
        (0, 0) => 0,
        // Subnormal: man * 2^-24, exactly representable as a normal f32.
        (0, _) => (man as f32 * f32::from_bits(0x3380_0000)).to_bits(),
        // Infinity, NaN (the payload kept, quiet bit set as the hardware does).
        (0x1f, 0) => 0x7f80_0000,
        (0x1f, _) => 0x7fc0_0000 | (man << 13),
        _ => ((exp + 112) << 23) | (man << 13),
    };
    f32::from_bits(sign | magnitude)
}

// The comparisons with F16C and with candle's AVX2 kernel need an x86-64 CPU.
#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use candle_core::quantized::{GgmlDType, QMatMul, QTensor};
    use candle_core::{Device, Module, Tensor};

    /// A Q8_0 matrix of `rows` by `cols` from a formula, ours and candle's.
    fn matrix(rows: usize, cols: usize) -> (Q8Matrix, QTensor) {
        let w: Vec<f32> = (0..rows * cols)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) / 17.0)
            .collect();
        let w = Tensor::from_vec(w, (rows, cols), &Device::Cpu).unwrap();
        let q = QTensor::quantize(&w, GgmlDType::Q8_0).unwrap();
        let ours = Q8Matrix::new(q.data().unwrap().into_owned(), rows, cols).unwrap();
        (ours, q)
    }

    fn input(m: usize, cols: usize) -> Vec<f32> {
        (0..m * cols)
            .map(|i| ((i * 53 % 89) as f32 - 44.0) / 9.0)
            .collect()
    }

    fn candles(q: &QMatMul, x: &[f32], m: usize, cols: usize) -> Vec<f32> {
        q.forward(&Tensor::from_vec(x.to_vec(), (m, cols), &Device::Cpu).unwrap())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    }

    /// Whether candle's Q8_0 products in this process are its AVX2 kernel
    /// `vec_dot_q8_0_q8_0` at every shape: the CPU has no VNNI (AVX-512 or
    /// AVX-VNNI), or `MISTRALRS_FORCE_AVX2=1` keeps candle off its repacked
    /// kernel (read once a process, hence the child process below).
    fn candle_is_its_avx2_kernel() -> bool {
        let vnni = std::arch::is_x86_feature_detected!("avx512vnni")
            || std::arch::is_x86_feature_detected!("avxvnni");
        has_avx2() && (!vnni || std::env::var_os("MISTRALRS_FORCE_AVX2").is_some_and(|v| v == "1"))
    }

    /// Every output element is candle's AVX2 kernel's bit for bit, for input
    /// row counts and weight row counts that leave every kind of tile and
    /// tail, rows of 96 values and of 512 (a multiple of 256, which candle
    /// multiplies by another kernel where the CPU has VNNI: then the
    /// comparison runs in a child process with candle kept to AVX2).
    #[test]
    fn products_are_candles_avx2_kernels_bit_for_bit() {
        if !has_avx2() {
            return;
        }
        if !candle_is_its_avx2_kernel() {
            let out = std::process::Command::new(std::env::current_exe().unwrap())
                .args([
                    "--exact",
                    "tests::products_are_candles_avx2_kernels_bit_for_bit",
                    "--test-threads=1",
                ])
                .env("MISTRALRS_FORCE_AVX2", "1")
                .output()
                .unwrap();
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success() && stdout.contains("1 passed"),
                "{stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
            return;
        }
        for cols in [96, 512] {
            for rows in [1usize, 3, 7, 12, 32] {
                let (ours, q) = matrix(rows, cols);
                let q = QMatMul::from_qtensor(q).unwrap();
                for m in [1usize, 2, 3, 4, 5, 9] {
                    let x = input(m, cols);
                    let want = candles(&q, &x, m, cols);
                    assert_eq!(
                        ours.matmul_with(Kernels::Avx2, &x, m).unwrap(),
                        want,
                        "{m} rows by {rows} of {cols}"
                    );
                }
            }
        }
    }

    /// Where candle takes its VNNI kernel (rows of a multiple of 256 values,
    /// 16 output rows at a time), its products are other values: the input
    /// is quantized to Q8_K (an f32 scale per 256 values) instead of Q8_0
    /// (an f16 scale per 32). Neither is the exact product of the matrix and
    /// the unquantized input; both are within a percent of its largest value.
    #[test]
    fn candles_vnni_kernel_differs_from_its_avx2_one_within_quantization() {
        if candle_is_its_avx2_kernel() || !has_avx2() {
            return;
        }
        let (cols, rows, m) = (512, 32, 3);
        let (ours, q) = matrix(rows, cols);
        let w = q
            .dequantize(&Device::Cpu)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        let x = input(m, cols);
        let vnni = candles(&QMatMul::from_qtensor(q).unwrap(), &x, m, cols);
        let avx2 = ours.matmul(&x, m).unwrap();
        assert_ne!(vnni, avx2, "candle's VNNI kernel was expected here");
        let exact: Vec<f64> = (0..m * rows)
            .map(|e| {
                let (r, j) = (e / rows, e % rows);
                (0..cols)
                    .map(|c| f64::from(x[r * cols + c]) * f64::from(w[j][c]))
                    .sum()
            })
            .collect();
        let largest = exact.iter().fold(0f64, |a, v| a.max(v.abs()));
        let worst = |got: &[f32]| {
            got.iter()
                .zip(&exact)
                .fold(0f64, |a, (&g, &e)| a.max((f64::from(g) - e).abs()))
                / largest
        };
        let (vnni, avx2) = (worst(&vnni), worst(&avx2));
        eprintln!("worst error over the largest: VNNI {vnni:.2e}, AVX2 {avx2:.2e}");
        assert!(vnni < 1e-2 && avx2 < 1e-2, "VNNI {vnni}, AVX2 {avx2}");
    }

    /// The portable path is the AVX2 one bit for bit: random blocks (every
    /// byte value, -128 included, and scales of every exponent), every tile
    /// and tail.
    #[test]
    fn the_portable_path_gives_the_avx2_paths_bits() {
        if !has_avx2() {
            return;
        }
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let cols = 160;
        let blocks = cols / BLOCK;
        for rows in [1usize, 2, 3, 5, 9] {
            let mut bytes = vec![0u8; rows * blocks * BLOCK_BYTES];
            for block in bytes.chunks_exact_mut(BLOCK_BYTES) {
                // A finite f16 scale, subnormals included.
                let bits = loop {
                    let b = next() as u16;
                    if (b >> 10) & 0x1f != 0x1f {
                        break b;
                    }
                };
                block[..2].copy_from_slice(&bits.to_le_bytes());
                for b in &mut block[2..] {
                    *b = next() as u8;
                }
            }
            let ours = Q8Matrix::new(bytes, rows, cols).unwrap();
            for m in [1usize, 2, 4, 6] {
                let x: Vec<f32> = (0..m * cols)
                    .map(|_| (next() % 20_001) as f32 / 1000.0 - 10.0)
                    .collect();
                let avx2 = ours.matmul_with(Kernels::Avx2, &x, m).unwrap();
                let portable = ours.matmul_with(Kernels::Portable, &x, m).unwrap();
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&portable), bits(&avx2), "{m} rows by {rows}");
            }
        }
    }

    /// Every f16, converted in plain Rust, is F16C's conversion.
    #[test]
    fn f16_conversion_is_f16cs_for_every_value() {
        if !has_avx2() {
            return;
        }
        for bits in 0..=u16::MAX {
            let block = [bits.to_le_bytes()[0], bits.to_le_bytes()[1]];
            // SAFETY: the CPU has F16C (has_avx2); two bytes are read.
            let hw = unsafe { scale(block.as_ptr()) };
            assert_eq!(f16_to_f32(bits).to_bits(), hw.to_bits(), "{bits:#06x}");
        }
    }

    #[test]
    fn a_misshapen_input_or_matrix_is_refused() {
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
