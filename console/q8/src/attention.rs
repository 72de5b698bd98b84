//! Attention over a KV cache, the same bits on every CPU.
//!
//! candle's attention products go through `gemm`, whose summation order is
//! the CPU's: it picks AVX-512 or AVX2 micro-kernels at run time (the
//! workspace turns on its `x86-v4`), sums a single token's dot products
//! across as many lanes as the vector holds, and splits long sums by the L1
//! cache's geometry. The same token then gets other last bits on another
//! machine, and the 8-bit quantization of every matmul's input makes those
//! grow into other logits and, at a near tie, another reply.
//!
//! Here every value is one chain of operations in a fixed order, whatever
//! the vector width: a score is `q · k` summed dimension after dimension by
//! fused multiply-adds from 0, times the scale; the softmax takes the
//! maximum, `exp` of each score less it, their sum in candle's `vec_sum`
//! order (32 partial sums, reduced as candle reduces them, the tail added
//! one by one) and divides; an output is the weighted values summed key
//! after key by fused multiply-adds from 0. The vectors run across keys (for
//! the scores) and across dimensions (for the output), never along a sum, so
//! the AVX2 path and the portable one ([`crate::Kernels`]) give the same
//! bits, and a query gets the same bits whether it is read alone or with
//! others: a prompt read at once is its tokens read one at a time.

use crate::Kernels;

/// Keys a panel of the key cache holds side by side: one AVX2 vector.
const PANEL: usize = 8;

/// A layer's keys and values: `n_kv` heads of `head_dim` values, room for
/// `capacity` positions. The keys are kept transposed, in panels: for each
/// head, each run of 8 positions is `head_dim` rows of 8 (the positions side
/// by side), so that a score's sum runs along one lane and a run of keys is
/// read from one place; the values position after position.
#[derive(Clone)]
pub struct KvCache {
    n_kv: usize,
    head_dim: usize,
    capacity: usize,
    /// `[n_kv][capacity / 8, rounded up][head_dim][8]`.
    k: Vec<f32>,
    /// `[n_kv][capacity][head_dim]`.
    v: Vec<f32>,
}

impl KvCache {
    pub fn new(n_kv: usize, head_dim: usize, capacity: usize) -> KvCache {
        KvCache {
            n_kv,
            head_dim,
            capacity,
            k: vec![0.0; n_kv * capacity.div_ceil(PANEL) * head_dim * PANEL],
            v: vec![0.0; n_kv * capacity * head_dim],
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Values of one head's keys: its panels.
    fn head_keys(&self) -> usize {
        self.capacity.div_ceil(PANEL) * self.head_dim * PANEL
    }

    /// A cache of room for `capacity` positions (at least `len`) holding this
    /// one's first `len`.
    pub fn resized(&self, len: usize, capacity: usize) -> KvCache {
        let len = len.min(self.capacity);
        let capacity = capacity.max(len);
        let mut c = KvCache::new(self.n_kv, self.head_dim, capacity);
        let hd = self.head_dim;
        let used = len.div_ceil(PANEL) * hd * PANEL;
        let (from, to) = (self.head_keys(), c.head_keys());
        for g in 0..self.n_kv {
            c.k[g * to..g * to + used].copy_from_slice(&self.k[g * from..g * from + used]);
            c.v[g * capacity * hd..(g * capacity + len) * hd]
                .copy_from_slice(&self.v[g * self.capacity * hd..(g * self.capacity + len) * hd]);
        }
        c
    }

    /// Writes the keys and values of tokens at positions `pos..`: `k` and
    /// `v` are `[t][n_kv][head_dim]`, one row a token. `None` where they are
    /// not whole rows of the same count, or run past the capacity.
    pub fn write(&mut self, pos: usize, k: &[f32], v: &[f32]) -> Option<()> {
        let row = self.n_kv * self.head_dim;
        if row == 0 || k.len() != v.len() || !k.len().is_multiple_of(row) {
            return None;
        }
        let t = k.len() / row;
        if pos.checked_add(t)? > self.capacity {
            return None;
        }
        let (hd, cap, per_head) = (self.head_dim, self.capacity, self.head_keys());
        for (i, (kr, vr)) in k.chunks_exact(row).zip(v.chunks_exact(row)).enumerate() {
            let p = pos + i;
            for g in 0..self.n_kv {
                let keys = &mut self.k[g * per_head..(g + 1) * per_head];
                for d in 0..hd {
                    keys[key_at(hd, d, p)] = kr[g * hd + d];
                }
                self.v[(g * cap + p) * hd..(g * cap + p + 1) * hd]
                    .copy_from_slice(&vr[g * hd..(g + 1) * hd]);
            }
        }
        Some(())
    }
}

/// Where dimension `d` of the key at position `j` is among a head's panels.
#[inline(always)]
fn key_at(hd: usize, d: usize, j: usize) -> usize {
    ((j / PANEL) * hd + d) * PANEL + j % PANEL
}

/// Rotary embeddings on interleaved pairs, in place: `x` is `[t][heads]
/// [head_dim]`, and token `i` turns by row `i` of `cos` and `sin` (`head_dim
/// / 2` values a row): each pair `(a, b)` becomes `(a cos - b sin, a sin + b
/// cos)`, as candle's `rope_i` computes it (two products and a sum each, no
/// fused multiply-add). `None` where `x` is not whole rows or the tables are
/// short.
pub fn rotate_pairs(
    x: &mut [f32],
    heads: usize,
    head_dim: usize,
    cos: &[f32],
    sin: &[f32],
) -> Option<()> {
    let (row, half) = (heads * head_dim, head_dim / 2);
    if row == 0 || !head_dim.is_multiple_of(2) || !x.len().is_multiple_of(row) {
        return None;
    }
    let t = x.len() / row;
    if cos.len() < t * half || sin.len() < t * half {
        return None;
    }
    for (i, token) in x.chunks_exact_mut(row).enumerate() {
        let (c, s) = (
            &cos[i * half..(i + 1) * half],
            &sin[i * half..(i + 1) * half],
        );
        for head in token.chunks_exact_mut(head_dim) {
            for (pair, (&c, &s)) in head.chunks_exact_mut(2).zip(c.iter().zip(s)) {
                let (a, b) = (pair[0], pair[1]);
                pair[0] = a * c - b * s;
                pair[1] = a * s + b * c;
            }
        }
    }
    Some(())
}

/// The attention of query tokens at positions `pos..`, `q` `[t][n_head]
/// [head_dim]` (already rotated), each over the cached keys at the positions
/// up to its own (written before: this is not checked), scores times
/// `scale`; query head `h` reads KV head `h / (n_head / n_kv)`. The heads'
/// outputs, `[t][n_head][head_dim]`. `None` where the shapes disagree or the
/// last query's position is past the capacity. Spread over candle's thread
/// pool, a token's KV head to a worker.
pub fn attention(
    cache: &KvCache,
    q: &[f32],
    n_head: usize,
    pos: usize,
    scale: f32,
) -> Option<Vec<f32>> {
    attention_with(crate::kernels(), cache, q, n_head, pos, scale)
}

fn attention_with(
    kernels: Kernels,
    cache: &KvCache,
    q: &[f32],
    n_head: usize,
    pos: usize,
    scale: f32,
) -> Option<Vec<f32>> {
    let (n_kv, hd) = (cache.n_kv, cache.head_dim);
    if n_kv == 0 || hd == 0 || !n_head.is_multiple_of(n_kv) || n_head == 0 {
        return None;
    }
    let row = n_head * hd;
    if !q.len().is_multiple_of(row) {
        return None;
    }
    let t = q.len() / row;
    if pos.checked_add(t)? > cache.capacity {
        return None;
    }
    let group = n_head / n_kv;
    let mut out = vec![0f32; q.len()];
    let out_at = out.as_mut_ptr() as usize;
    candle_core::utils::barrier_pool().execute_chunked(t * n_kv, |range| {
        let mut p = Vec::new();
        for unit in range {
            let (i, g) = (unit / n_kv, unit % n_kv);
            let n = pos + i + 1;
            // The group's query heads, up to four at a time (they share
            // each key they read).
            let mut h = g * group;
            while h < (g + 1) * group {
                let r = ((g + 1) * group - h).min(4);
                p.resize(r * n, 0.0);
                let at = i * row + h * hd;
                // SAFETY: each (token, head) row of `out` is written by the
                // one worker that holds its unit, and `out` outlives the
                // pool's call.
                let y =
                    unsafe { std::slice::from_raw_parts_mut((out_at as *mut f32).add(at), r * hd) };
                heads(kernels, cache, g, &q[at..at + r * hd], n, scale, &mut p, y);
                h += r;
            }
        }
    });
    Some(out)
}

/// Query heads (`q`, one to four rows of `head_dim`) over the first `n`
/// positions of KV head `g`: each head's scores into its row of `p` (`n`
/// long), their softmax, the weighted values into its row of `y`.
#[allow(clippy::too_many_arguments)]
fn heads(
    kernels: Kernels,
    cache: &KvCache,
    g: usize,
    q: &[f32],
    n: usize,
    scale: f32,
    p: &mut [f32],
    y: &mut [f32],
) {
    let (hd, cap, per_head) = (cache.head_dim, cache.capacity, cache.head_keys());
    let kt = &cache.k[g * per_head..(g + 1) * per_head];
    let v = &cache.v[g * cap * hd..(g * cap + n) * hd];
    match kernels {
        // SAFETY: Avx2 is chosen only where the CPU has AVX2 and FMA.
        #[cfg(target_arch = "x86_64")]
        Kernels::Avx2 => unsafe { scores_avx2(kt, q, hd, n, scale, p) },
        _ => {
            for (qh, ph) in q.chunks_exact(hd).zip(p.chunks_exact_mut(n)) {
                scores_portable(kt, qh, n, scale, ph);
            }
        }
    }
    for ph in p.chunks_exact_mut(n) {
        softmax(ph);
    }
    match kernels {
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernels::Avx2 => unsafe { weighted_avx2(p, n, v, y) },
        _ => {
            for (ph, yh) in p.chunks_exact(n).zip(y.chunks_exact_mut(hd)) {
                weighted_portable(ph, v, yh);
            }
        }
    }
}

/// `p[j] = (sum over d of q[d] * k[j][d], from 0, d ascending) * scale`.
fn scores_portable(kt: &[f32], q: &[f32], n: usize, scale: f32, p: &mut [f32]) {
    let hd = q.len();
    for (j, s) in p[..n].iter_mut().enumerate() {
        let mut acc = 0f32;
        for (d, &qd) in q.iter().enumerate() {
            acc = qd.mul_add(kt[key_at(hd, d, j)], acc);
        }
        *s = acc * scale;
    }
}

/// `scores_portable` for the one to four heads of `q` (rows of `hd`), into
/// their rows of `p` (`n` long): a panel's eight keys a vector, each panel
/// loaded once for all the heads.
///
/// # Safety
/// The CPU has AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn scores_avx2(kt: &[f32], q: &[f32], hd: usize, n: usize, scale: f32, p: &mut [f32]) {
    let r = q.len() / hd;
    assert!((1..=4).contains(&r) && kt.len() >= n.div_ceil(PANEL) * hd * PANEL && p.len() >= r * n);
    // SAFETY: as this function's, with the bounds just asserted.
    let j = unsafe {
        match r {
            1 => key_blocks::<1, 4>(kt, q, hd, n, scale, p, 0),
            2 => key_blocks::<2, 4>(kt, q, hd, n, scale, p, 0),
            3 => key_blocks::<3, 2>(kt, q, hd, n, scale, p, 0),
            _ => key_blocks::<4, 2>(kt, q, hd, n, scale, p, 0),
        }
    };
    let j = unsafe {
        match r {
            1 => key_blocks::<1, 1>(kt, q, hd, n, scale, p, j),
            2 => key_blocks::<2, 1>(kt, q, hd, n, scale, p, j),
            3 => key_blocks::<3, 1>(kt, q, hd, n, scale, p, j),
            _ => key_blocks::<4, 1>(kt, q, hd, n, scale, p, j),
        }
    };
    for (qh, ph) in q.chunks_exact(hd).zip(p.chunks_exact_mut(n)) {
        for (j, s) in ph.iter_mut().enumerate().skip(j) {
            let mut acc = 0f32;
            for (d, &qd) in qh.iter().enumerate() {
                acc = qd.mul_add(kt[key_at(hd, d, j)], acc);
            }
            *s = acc * scale;
        }
    }
}

/// The scores of `R` heads for keys `j..` (`j` at a panel's start) in runs
/// of `B` panels, as far as whole runs go; the first key not done.
///
/// # Safety
/// The CPU has AVX2 and FMA; `q` holds `R` rows of `hd`, `kt` the panels of
/// `n` keys, `p` `R` rows of `n`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn key_blocks<const R: usize, const B: usize>(
    kt: &[f32],
    q: &[f32],
    hd: usize,
    n: usize,
    scale: f32,
    p: &mut [f32],
    mut j: usize,
) -> usize {
    use std::arch::x86_64::*;
    let (kp, pp) = (kt.as_ptr(), p.as_mut_ptr());
    let sc = _mm256_set1_ps(scale);
    // SAFETY (loads and stores): j + 8 * B <= n, so every panel read holds
    // keys below n, and every score written is within row r of `p`.
    while j + PANEL * B <= n {
        let panels: [*const f32; B] =
            std::array::from_fn(|b| unsafe { kp.add((j / PANEL + b) * hd * PANEL) });
        let mut acc = [[_mm256_setzero_ps(); B]; R];
        for d in 0..hd {
            let k: [__m256; B] =
                std::array::from_fn(|b| unsafe { _mm256_loadu_ps(panels[b].add(d * PANEL)) });
            for (r, acc) in acc.iter_mut().enumerate() {
                let qv = _mm256_set1_ps(q[r * hd + d]);
                for (acc, &k) in acc.iter_mut().zip(&k) {
                    *acc = _mm256_fmadd_ps(qv, k, *acc);
                }
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            for (b, acc) in acc.iter().enumerate() {
                unsafe { _mm256_storeu_ps(pp.add(r * n + j + PANEL * b), _mm256_mul_ps(*acc, sc)) };
            }
        }
        j += PANEL * B;
    }
    j
}

/// In place: `exp(p[j] - max)`, divided by their sum in candle's `vec_sum`
/// order (its AVX2 one: the values of each whole run of 32 into 32 partial
/// sums, those reduced as its `vec_reduce` does, the rest added in order).
fn softmax(p: &mut [f32]) {
    let max = p.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x));
    for x in p.iter_mut() {
        *x = (*x - max).exp();
    }
    let mut part = [0f32; 32];
    let whole = p.len() / 32 * 32;
    for run in p[..whole].chunks_exact(32) {
        for (s, &x) in part.iter_mut().zip(run) {
            *s += x;
        }
    }
    let x: [f32; 8] =
        std::array::from_fn(|l| (part[l] + part[8 + l]) + (part[16 + l] + part[24 + l]));
    let t: [f32; 4] = std::array::from_fn(|l| x[l] + x[l + 4]);
    let mut sum = (t[0] + t[1]) + (t[2] + t[3]);
    for &e in &p[whole..] {
        sum += e;
    }
    for x in p.iter_mut() {
        *x /= sum;
    }
}

/// `y[d] = sum over j of p[j] * v[j][d], from 0, j ascending`.
fn weighted_portable(p: &[f32], v: &[f32], y: &mut [f32]) {
    let hd = y.len();
    y.fill(0.0);
    for (&pj, row) in p.iter().zip(v.chunks_exact(hd)) {
        for (acc, &x) in y.iter_mut().zip(row) {
            *acc = pj.mul_add(x, *acc);
        }
    }
}

/// `weighted_portable` for the one to four heads of `p` (rows of `n`
/// weights) into their rows of `y` (`hd` long): eight dimensions a vector,
/// each value row loaded once for all the heads.
///
/// # Safety
/// The CPU has AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn weighted_avx2(p: &[f32], n: usize, v: &[f32], y: &mut [f32]) {
    let r = p.len() / n;
    let hd = y.len() / r;
    assert!((1..=4).contains(&r) && v.len() >= n * hd && y.len() == r * hd);
    // SAFETY: as this function's, with the bounds just asserted.
    let d = unsafe {
        match r {
            1 => value_blocks::<1, 8>(p, n, v, y, hd, 0),
            2 => value_blocks::<2, 4>(p, n, v, y, hd, 0),
            3 => value_blocks::<3, 4>(p, n, v, y, hd, 0),
            _ => value_blocks::<4, 2>(p, n, v, y, hd, 0),
        }
    };
    let d = unsafe {
        match r {
            1 => value_blocks::<1, 1>(p, n, v, y, hd, d),
            2 => value_blocks::<2, 1>(p, n, v, y, hd, d),
            3 => value_blocks::<3, 1>(p, n, v, y, hd, d),
            _ => value_blocks::<4, 1>(p, n, v, y, hd, d),
        }
    };
    for (ph, yh) in p.chunks_exact(n).zip(y.chunks_exact_mut(hd)) {
        for (d, y) in yh.iter_mut().enumerate().skip(d) {
            let mut acc = 0f32;
            for (j, &pj) in ph.iter().enumerate() {
                acc = pj.mul_add(v[j * hd + d], acc);
            }
            *y = acc;
        }
    }
}

/// The outputs of `R` heads for dimensions `d..` in runs of `B` vectors, as
/// far as whole runs go; the first dimension not done.
///
/// # Safety
/// The CPU has AVX2 and FMA; `p` holds `R` rows of `n`, `v` `n` rows of
/// `hd`, `y` `R` rows of `hd`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn value_blocks<const R: usize, const B: usize>(
    p: &[f32],
    n: usize,
    v: &[f32],
    y: &mut [f32],
    hd: usize,
    mut d: usize,
) -> usize {
    use std::arch::x86_64::*;
    let (vp, yp) = (v.as_ptr(), y.as_mut_ptr());
    // SAFETY (loads and stores): d + 8 * B <= hd, so every load is within
    // row j of `v` and every store within row r of `y`.
    while d + 8 * B <= hd {
        let mut acc = [[_mm256_setzero_ps(); B]; R];
        for j in 0..n {
            let w: [__m256; R] = std::array::from_fn(|r| _mm256_set1_ps(p[r * n + j]));
            for b in 0..B {
                let x = unsafe { _mm256_loadu_ps(vp.add(j * hd + d + 8 * b)) };
                for (acc, &w) in acc.iter_mut().zip(&w) {
                    acc[b] = _mm256_fmadd_ps(w, x, acc[b]);
                }
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            for (b, acc) in acc.iter().enumerate() {
                unsafe { _mm256_storeu_ps(yp.add(r * hd + d + 8 * b), *acc) };
            }
        }
        d += 8 * B;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s % 40_001) as f32 / 10_000.0 - 2.0
            })
            .collect()
    }

    /// A cache of `len` positions from a formula, and queries for `t` tokens
    /// after `len - t` of them.
    fn case(n_kv: usize, hd: usize, len: usize, cap: usize, seed: u64) -> KvCache {
        let mut c = KvCache::new(n_kv, hd, cap);
        let k = values(len * n_kv * hd, seed);
        let v = values(len * n_kv * hd, seed + 1);
        c.write(0, &k, &v).unwrap();
        c
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The AVX2 path is the portable one bit for bit: head sizes with and
    /// without a tail of eight, key counts around every vector boundary,
    /// query heads grouped by one, three and four per KV head.
    #[test]
    fn the_avx2_path_gives_the_portable_paths_bits() {
        if crate::kernels() != Kernels::Avx2 {
            return;
        }
        for (n_kv, group, hd) in [(1, 1, 8), (3, 3, 64), (2, 4, 12), (1, 2, 72)] {
            for len in [1usize, 7, 8, 9, 31, 32, 33, 47, 65, 150] {
                let cache = case(n_kv, hd, len, len + 3, len as u64);
                for t in [1, len.min(3), len] {
                    let q = values(t * n_kv * group * hd, 99 + t as u64);
                    let pos = len - t;
                    let a = attention_with(Kernels::Avx2, &cache, &q, n_kv * group, pos, 0.125);
                    let b = attention_with(Kernels::Portable, &cache, &q, n_kv * group, pos, 0.125);
                    assert_eq!(
                        bits(&a.unwrap()),
                        bits(&b.unwrap()),
                        "{n_kv} KV heads of {hd}, {group} queries each, {t} tokens after {pos}"
                    );
                }
            }
        }
    }

    /// A query gets the same bits read alone as read with the tokens before
    /// it (a prompt at once is its tokens one at a time); a resized cache
    /// answers as the original.
    #[test]
    fn a_query_reads_the_same_alone_or_in_a_batch() {
        let (n_kv, group, hd, len) = (3, 3, 64, 40);
        let cache = case(n_kv, hd, len, len, 5);
        let row = n_kv * group * hd;
        let q = values(len * row, 6);
        let all = attention(&cache, &q, n_kv * group, 0, 0.125).unwrap();
        let grown = cache.resized(len, 2 * len);
        for i in 0..len {
            let one = &q[i * row..(i + 1) * row];
            let alone = attention(&cache, one, n_kv * group, i, 0.125).unwrap();
            assert_eq!(
                bits(&alone),
                bits(&all[i * row..(i + 1) * row]),
                "token {i}"
            );
            let again = attention(&grown, one, n_kv * group, i, 0.125).unwrap();
            assert_eq!(bits(&again), bits(&alone), "token {i}, resized");
        }
    }

    /// Against attention in f64 straight from its definition: within a few
    /// units in the last place of f32.
    #[test]
    fn attention_is_softmax_of_scaled_scores_times_values() {
        let (n_kv, group, hd, len) = (2, 2, 16, 50);
        let k = values(len * n_kv * hd, 7);
        let v = values(len * n_kv * hd, 8);
        let mut cache = KvCache::new(n_kv, hd, len);
        cache.write(0, &k, &v).unwrap();
        let t = 3;
        let pos = len - t;
        let n_head = n_kv * group;
        let q = values(t * n_head * hd, 9);
        let got = attention(&cache, &q, n_head, pos, 0.25).unwrap();
        for i in 0..t {
            for h in 0..n_head {
                let g = h / group;
                let qh = &q[(i * n_head + h) * hd..][..hd];
                let n = pos + i + 1;
                let s: Vec<f64> = (0..n)
                    .map(|j| {
                        let kj = &k[(j * n_kv + g) * hd..][..hd];
                        qh.iter()
                            .zip(kj)
                            .map(|(&a, &b)| a as f64 * b as f64)
                            .sum::<f64>()
                            * 0.25
                    })
                    .collect();
                let max = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let e: Vec<f64> = s.iter().map(|x| (x - max).exp()).collect();
                let sum: f64 = e.iter().sum();
                for d in 0..hd {
                    let want: f64 = (0..n)
                        .map(|j| e[j] / sum * v[(j * n_kv + g) * hd + d] as f64)
                        .sum();
                    let y = got[(i * n_head + h) * hd + d] as f64;
                    assert!(
                        (y - want).abs() <= 1e-5,
                        "token {i} head {h} dim {d}: {y} against {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn misshapen_queries_and_writes_are_refused() {
        let mut c = KvCache::new(2, 8, 4);
        assert!(c.write(0, &[0.0; 16], &[0.0; 15]).is_none());
        assert!(
            c.write(3, &[0.0; 32], &[0.0; 32]).is_none(),
            "past the capacity"
        );
        assert!(c.write(2, &[0.0; 32], &[0.0; 32]).is_some());
        assert!(attention(&c, &[0.0; 33], 4, 0, 1.0).is_none());
        assert!(
            attention(&c, &[0.0; 32], 3, 0, 1.0).is_none(),
            "3 heads over 2"
        );
        assert!(
            attention(&c, &[0.0; 64], 4, 3, 1.0).is_none(),
            "past the capacity"
        );
        assert_eq!(attention(&c, &[0.0; 64], 4, 2, 1.0).unwrap().len(), 64);
    }
}
