//! The llama decoder the embedded planner runs (SmolLM2 is one), shaped for
//! decoding one token at a time on a small CPU, and giving the same bits on
//! every CPU:
//!
//! - the quantized matmuls that read the same input run as one (q, k and v;
//!   gate and up), so each step has fewer parallel regions to start and join;
//! - the Q8_0 products are `moa_q8`'s, which read a weight row once for all
//!   the rows of the input (a prompt, a drafted run of tokens), and the
//!   attention is `moa_q8::attention`'s, over a KV cache written in place
//!   (each KV head once, read by the query heads that share it);
//! - a constrained step asks for the logits of the tokens the grammar allows
//!   only, which for most steps is a few rows of the 49,152-row output matrix;
//! - [`Model::forward_each`] reads a drafted run of tokens in one pass, each
//!   token attending as its own step would (the embedded provider keeps the
//!   run while greedy decoding picks it, [`Model::truncate`] forgets the rest).
//!
//! The same bits on every CPU, because the planner's reply must not depend on
//! the machine: the activations are quantized to 8 bits before each matmul, so
//! a difference in the last bit of an attention score can move a value across
//! a rounding step, the logits by tenths a few tokens later, and at a near tie
//! the token greedy decoding picks. candle's own kernels are not that: its f32
//! matmuls go through `gemm`, which picks AVX-512 or AVX2 micro-kernels at run
//! time (with other summation orders) and blocks long sums by the cache's
//! size, and its Q8_0 product takes another kernel on CPUs with VNNI. So the
//! products and the attention here are `moa_q8`'s (one fixed order of
//! operations, an AVX2 path and a portable one with the same bits); what is
//! left of candle (the norms, SiLU, the residual sums) is element-wise or
//! sums in a fixed order, the same on every CPU. The transcendental functions
//! (`exp` in the softmax and SiLU, `sin` and `cos` of the rotary tables) are
//! the C library's: glibc picks the same code for them on every CPU with FMA,
//! which every CPU with AVX2 has.
//!
//! The arithmetic is `candle_transformers::models::quantized_llama`'s, not its
//! bits: the same products (moa-q8's are candle's AVX2 Q8_0 kernel bit for
//! bit), norms, rotations and softmax, but attention's sums in moa-q8's order.
//! `tests/plan_embedded.rs` states what is bit for bit (the decoder against
//! itself: forced onto the portable kernels, a prompt at once or in parts or
//! token by token, a fork, a draft) and what within a tolerance (against
//! `quantized_llama`, whose arithmetic is the CPU's: the logits within ε, its
//! greedy picks but at near ties). A matrix of another block type than Q8_0
//! (the embedded provider loads a Q8_0 copy of its model) is candle's product,
//! and as much the CPU's as candle's is.

use candle_core::quantized::{gguf_file, GgmlDType, QMatMul, QStorage, QTensor};
use candle_core::{DType, Device, IndexOp, Module, Result, Tensor};
use moa_q8::attention::KvCache;
use std::borrow::Cow;
use std::sync::Arc;

/// The kernels' path in this process (AVX2 or portable, the same bits):
/// `MOA_Q8_PORTABLE=1` forces the portable one, as on a CPU without AVX2.
pub use moa_q8::{kernels, Kernels};

/// Positions the rotary tables cover: the longest prompt and reply together.
pub const MAX_POSITIONS: usize = 4096;

/// A quantized weight matrix: ours where it is Q8_0 (`moa_q8`: the weights
/// read once for all the input's rows, the same bits on every CPU), else
/// candle's.
enum Linear {
    Q8(moa_q8::Q8Matrix),
    Candle(QMatMul, usize),
}

impl Linear {
    fn new(t: QTensor) -> Result<Linear> {
        let (rows, cols) = t.shape().dims2()?;
        if t.dtype() == GgmlDType::Q8_0 {
            if let Some(m) = moa_q8::Q8Matrix::new(t.data()?.into_owned(), rows, cols) {
                return Ok(Linear::Q8(m));
            }
        }
        Ok(Linear::Candle(QMatMul::from_qtensor(t)?, cols))
    }

    /// `x` (`m` rows of `cols` values) times the matrix transposed: `m` rows
    /// of the matrix's row count.
    fn forward(&self, x: &[f32], m: usize) -> Result<Vec<f32>> {
        match self {
            Linear::Q8(q) => q.matmul(x, m).ok_or_else(|| {
                candle_core::Error::Msg(format!(
                    "a product of {} values in {m} rows with a matrix of {} columns",
                    x.len(),
                    q.cols()
                ))
            }),
            Linear::Candle(q, cols) => {
                let x = Tensor::from_slice(x, (m, *cols), &Device::Cpu)?;
                q.forward(&x)?.flatten_all()?.to_vec1::<f32>()
            }
        }
    }
}

/// Matmuls over one input: one fused matmul whose output columns are the
/// parts side by side, or (where the parts' types differ) one per part.
struct Projections {
    fused: Option<Linear>,
    parts: Vec<Linear>,
    widths: Vec<usize>,
}

impl Projections {
    fn new(parts: Vec<QTensor>) -> Result<Projections> {
        let widths = parts
            .iter()
            .map(|t| t.shape().dims2().map(|d| d.0))
            .collect::<Result<Vec<_>>>()?;
        let fused = match stacked_rows(&parts)? {
            Some(t) => Some(Linear::new(t)?),
            None => None,
        };
        let parts = if fused.is_some() {
            Vec::new()
        } else {
            parts.into_iter().map(Linear::new).collect::<Result<_>>()?
        };
        Ok(Projections {
            fused,
            parts,
            widths,
        })
    }

    /// Each part's output for `x` (`m` rows), `m` rows of the part's width.
    fn forward(&self, x: &[f32], m: usize) -> Result<Vec<Vec<f32>>> {
        let Some(fused) = &self.fused else {
            return self.parts.iter().map(|p| p.forward(x, m)).collect();
        };
        let all = fused.forward(x, m)?;
        let total: usize = self.widths.iter().sum();
        let mut at = 0;
        Ok(self
            .widths
            .iter()
            .map(|&w| {
                // A row's slice at a time: this crate is unoptimised in the
                // dev profile, a copy per value would cost more than the
                // attention.
                let mut part = Vec::with_capacity(m * w);
                for row in all.chunks_exact(total) {
                    part.extend_from_slice(&row[at..at + w]);
                }
                at += w;
                part
            })
            .collect())
    }
}

/// One matrix of `parts`' rows in order, where they are all of one block type
/// with one row length (a block-quantized row is its own run of bytes).
fn stacked_rows(parts: &[QTensor]) -> Result<Option<QTensor>> {
    let Some(first) = parts.first() else {
        return Ok(None);
    };
    let dtype = first.dtype();
    let (_, k) = first.shape().dims2()?;
    if matches!(dtype, GgmlDType::F32 | GgmlDType::F16 | GgmlDType::BF16) {
        return Ok(None);
    }
    let mut rows = 0;
    let mut bytes = Vec::new();
    for p in parts {
        let (n, pk) = p.shape().dims2()?;
        if p.dtype() != dtype || pk != k {
            return Ok(None);
        }
        rows += n;
        bytes.extend_from_slice(&p.data()?);
    }
    let storage = QStorage::from_data(Cow::Owned(bytes), &Device::Cpu, dtype)?;
    Ok(Some(QTensor::new(storage, (rows, k))?))
}

struct Layer {
    attn_norm: Tensor,
    /// Query, key and value.
    qkv: Projections,
    out: Linear,
    ffn_norm: Tensor,
    /// Gate and up.
    gate_up: Projections,
    down: Linear,
}

/// The output matrix's rows as bytes, to build the matrix of a step's
/// allowed tokens from.
struct OutputRows {
    bytes: Vec<u8>,
    row_bytes: usize,
    dtype: GgmlDType,
}

/// The weights, shared by every copy of a model.
pub struct Weights {
    embeddings: Tensor,
    layers: Vec<Layer>,
    norm: Tensor,
    output: Linear,
    output_rows: Option<OutputRows>,
    hidden: usize,
    vocab: usize,
    n_head: usize,
    n_kv_head: usize,
    head_dim: usize,
    eps: f32,
    /// cos and sin of every position's rotation angles, `[MAX_POSITIONS]
    /// [head_dim / 2]`.
    cos: Vec<f32>,
    sin: Vec<f32>,
}

impl Weights {
    /// A llama GGUF (`general.architecture = "llama"`: rotary embeddings on
    /// interleaved pairs, one feed-forward per layer).
    pub fn from_gguf<R: std::io::Seek + std::io::Read>(
        ct: &gguf_file::Content,
        reader: &mut R,
    ) -> Result<Weights> {
        let device = &Device::Cpu;
        let md = |k: &str| {
            ct.metadata
                .get(k)
                .ok_or_else(|| candle_core::Error::Msg(format!("no {k} in the model's metadata")))
        };
        let arch = md("general.architecture")?.to_string()?.clone();
        if arch != "llama" {
            candle_core::bail!("the model is a {arch}, not a llama");
        }
        if md("llama.expert_count")
            .and_then(|v| v.to_u32())
            .unwrap_or(0)
            > 1
        {
            candle_core::bail!("a mixture-of-experts llama is not supported");
        }
        let n_head = md("llama.attention.head_count")?.to_u32()? as usize;
        let n_kv_head = md("llama.attention.head_count_kv")?.to_u32()? as usize;
        let blocks = md("llama.block_count")?.to_u32()? as usize;
        let hidden = md("llama.embedding_length")?.to_u32()? as usize;
        let rope_dim = md("llama.rope.dimension_count")?.to_u32()? as usize;
        let eps = md("llama.attention.layer_norm_rms_epsilon")?.to_f32()?;
        let freq_base = md("llama.rope.freq_base")
            .and_then(|v| v.to_f32())
            .unwrap_or(10000.0);
        if n_head == 0
            || n_kv_head == 0
            || !n_head.is_multiple_of(n_kv_head)
            || !hidden.is_multiple_of(n_head)
        {
            candle_core::bail!("{n_head} heads over {n_kv_head} KV heads of {hidden} values");
        }
        let head_dim = hidden / n_head;
        if rope_dim != head_dim || !head_dim.is_multiple_of(2) {
            candle_core::bail!("rotary embeddings of {rope_dim} values on heads of {head_dim}");
        }
        let (cos, sin) = rotary_tables(rope_dim, freq_base);
        let mut tensor = |name: &str| ct.tensor(reader, name, device);
        let embeddings_q = tensor("token_embd.weight")?;
        let embeddings = embeddings_q.dequantize(device)?;
        let vocab = embeddings.dims2()?.0;
        let norm = tensor("output_norm.weight")?.dequantize(device)?;
        let output_q = tensor("output.weight").unwrap_or(embeddings_q);
        let output_rows = match output_q.dtype() {
            GgmlDType::F32 | GgmlDType::F16 | GgmlDType::BF16 => None,
            dtype => Some(OutputRows {
                bytes: output_q.data()?.into_owned(),
                row_bytes: hidden / dtype.block_size() * dtype.type_size(),
                dtype,
            }),
        };
        let output = Linear::new(output_q)?;
        let mut layers = Vec::with_capacity(blocks);
        for i in 0..blocks {
            let mut w = |name: &str| tensor(&format!("blk.{i}.{name}.weight"));
            layers.push(Layer {
                attn_norm: w("attn_norm")?.dequantize(device)?,
                qkv: Projections::new(vec![w("attn_q")?, w("attn_k")?, w("attn_v")?])?,
                out: Linear::new(w("attn_output")?)?,
                ffn_norm: w("ffn_norm")?.dequantize(device)?,
                gate_up: Projections::new(vec![w("ffn_gate")?, w("ffn_up")?])?,
                down: Linear::new(w("ffn_down")?)?,
            });
        }
        Ok(Weights {
            embeddings,
            layers,
            norm,
            output,
            output_rows,
            hidden,
            vocab,
            n_head,
            n_kv_head,
            head_dim,
            eps,
            cos,
            sin,
        })
    }

    pub fn vocab(&self) -> usize {
        self.vocab
    }
}

/// cos and sin of every position's rotation angles, `[MAX_POSITIONS][dim /
/// 2]`: the angle of position `p` and pair `i` is `p * theta_i` rounded once
/// to f32 (what candle's `[p] x [theta]` matmul of depth one gives).
fn rotary_tables(dim: usize, freq_base: f32) -> (Vec<f32>, Vec<f32>) {
    let theta: Vec<f32> = (0..dim)
        .step_by(2)
        .map(|i| 1f32 / freq_base.powf(i as f32 / dim as f32))
        .collect();
    let angles = (0..MAX_POSITIONS).flat_map(|p| theta.iter().map(move |&t| p as f32 * t));
    angles.map(|a| (a.cos(), a.sin())).unzip()
}

/// A model at a position: the shared weights and its own KV cache.
pub struct Model {
    w: Arc<Weights>,
    cache: Vec<KvCache>,
    capacity: usize,
    len: usize,
}

impl Model {
    pub fn new(w: Arc<Weights>) -> Model {
        Model {
            w,
            cache: Vec::new(),
            capacity: 0,
            len: 0,
        }
    }

    /// Positions read so far.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// A copy with its own cache (written in place, so copies must not share
    /// it), with room for `room` positions after those read.
    pub fn fork(&self, room: usize) -> Result<Model> {
        Ok(self.with_capacity((self.len + room).min(MAX_POSITIONS)))
    }

    /// A copy whose cache holds `capacity` positions (at least those read).
    fn with_capacity(&self, capacity: usize) -> Model {
        let capacity = capacity.max(self.len);
        let w = &self.w;
        let cache = (0..w.layers.len())
            .map(|i| match self.cache.get(i) {
                Some(c) => c.resized(self.len, capacity),
                None => KvCache::new(w.n_kv_head, w.head_dim, capacity),
            })
            .collect();
        Model {
            w: self.w.clone(),
            cache,
            capacity,
            len: self.len,
        }
    }

    /// Room for `more` positions after those read: the cache grows by doubling.
    pub fn reserve(&mut self, more: usize) -> Result<()> {
        let need = self.len + more;
        if need > MAX_POSITIONS {
            candle_core::bail!(
                "{need} positions are more than the model's {MAX_POSITIONS} (a shorter prompt or a lower max_tokens)"
            );
        }
        if need > self.capacity || self.cache.len() != self.w.layers.len() {
            let capacity = need.max(self.capacity * 2).min(MAX_POSITIONS);
            *self = self.with_capacity(capacity);
        }
        Ok(())
    }

    /// Reads `tokens` after the positions read so far; the hidden state after
    /// the last of them, normalised, `[1, hidden]`: [`Model::logits`] of it.
    pub fn forward(&mut self, tokens: &[u32]) -> Result<Tensor> {
        let x = self.read(tokens)?;
        x.i((.., tokens.len() - 1, ..))
    }

    /// Reads `tokens` as if one step each (the same bits as `forward` of one
    /// token after another: each token attends to the keys up to its own,
    /// whatever is read beside it), in one pass over the weights; the
    /// normalised hidden state after each of them. What a drafted run of
    /// tokens is verified with.
    pub fn forward_each(&mut self, tokens: &[u32]) -> Result<Vec<Tensor>> {
        let x = self.read(tokens)?;
        (0..tokens.len()).map(|i| x.i((.., i, ..))).collect()
    }

    /// Forgets the positions from `len` on (a rejected draft's), as if they
    /// had never been read.
    pub fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }

    /// The normalised hidden states after `tokens`, `[1, t, hidden]`.
    fn read(&mut self, tokens: &[u32]) -> Result<Tensor> {
        let t = tokens.len();
        if t == 0 {
            candle_core::bail!("no tokens to read");
        }
        self.reserve(t)?;
        let w = self.w.clone();
        let pos = self.len;
        let ids = Tensor::new(tokens, &Device::Cpu)?;
        let mut x = w
            .embeddings
            .index_select(&ids, 0)?
            .reshape((1, t, w.hidden))?;
        for (layer, cache) in w.layers.iter().zip(self.cache.iter_mut()) {
            let h = candle_nn::ops::rms_norm(&x, &layer.attn_norm, w.eps)?;
            let attn = attention(&w, layer, cache, &h, pos)?;
            let x1 = (attn + &x)?;
            let h = candle_nn::ops::rms_norm(&x1, &layer.ffn_norm, w.eps)?;
            let gu = layer.gate_up.forward(&h.flatten_all()?.to_vec1()?, t)?;
            let [gate, up] = &gu[..] else {
                candle_core::bail!("gate and up are two parts");
            };
            let gate = Tensor::from_slice(gate, gate.len(), &Device::Cpu)?;
            let up = Tensor::from_slice(up, up.len(), &Device::Cpu)?;
            let act = (candle_nn::ops::silu(&gate)? * up)?.to_vec1::<f32>()?;
            let ff = layer.down.forward(&act, t)?;
            x = (Tensor::from_vec(ff, (1, t, w.hidden), &Device::Cpu)? + x1)?;
        }
        self.len += t;
        candle_nn::ops::rms_norm(&x, &w.norm, w.eps)
    }

    /// The logits of `tokens` (ascending ids) for a hidden state from
    /// [`Model::forward`], or of every token when `tokens` is `None`.
    pub fn logits(&self, hidden: &Tensor, tokens: Option<&[u32]>) -> Result<Vec<f32>> {
        let w = &self.w;
        let rows = match (tokens, &w.output_rows) {
            // A few rows: the matrix of those rows, the same kernel per row.
            (Some(ids), Some(rows)) if !ids.is_empty() && ids.len() * 8 <= w.vocab => {
                let mut bytes = Vec::with_capacity(ids.len() * rows.row_bytes);
                for &id in ids {
                    let at = id as usize * rows.row_bytes;
                    let row = rows.bytes.get(at..at + rows.row_bytes).ok_or_else(|| {
                        candle_core::Error::Msg(format!("token {id} is not in the vocabulary"))
                    })?;
                    bytes.extend_from_slice(row);
                }
                let storage = QStorage::from_data(Cow::Owned(bytes), &Device::Cpu, rows.dtype)?;
                Some(Linear::new(QTensor::new(storage, (ids.len(), w.hidden))?)?)
            }
            _ => None,
        };
        let h = hidden
            .flatten_all()?
            .to_dtype(DType::F32)?
            .to_vec1::<f32>()?;
        let all = rows.as_ref().unwrap_or(&w.output).forward(&h, 1)?;
        Ok(match (tokens, rows) {
            (Some(_), Some(_)) | (None, _) => all,
            (Some(ids), None) => ids
                .iter()
                .map(|&i| {
                    all.get(i as usize).copied().ok_or_else(|| {
                        candle_core::Error::Msg(format!("token {i} is not in the vocabulary"))
                    })
                })
                .collect::<Result<_>>()?,
        })
    }
}

/// One layer's attention for the normalised hidden states `h` (`[1, t,
/// hidden]`) of the tokens at positions `pos..`: q, k and v, the rotation of
/// q and k, k and v into the cache, `moa_q8::attention`, the output
/// projection; `[1, t, hidden]`.
fn attention(
    w: &Weights,
    layer: &Layer,
    cache: &mut KvCache,
    h: &Tensor,
    pos: usize,
) -> Result<Tensor> {
    let t = h.dim(1)?;
    let qkv = layer.qkv.forward(&h.flatten_all()?.to_vec1()?, t)?;
    let [q, k, v] = &qkv[..] else {
        candle_core::bail!("q, k and v are three parts");
    };
    let (mut q, mut k) = (q.clone(), k.clone());
    let half = w.head_dim / 2;
    let tables = (&w.cos[pos * half..], &w.sin[pos * half..]);
    let shapes = || {
        candle_core::Error::Msg(format!(
            "attention of {t} tokens' {} heads over {} KV heads of {} at position {pos}",
            w.n_head, w.n_kv_head, w.head_dim
        ))
    };
    moa_q8::attention::rotate_pairs(&mut q, w.n_head, w.head_dim, tables.0, tables.1)
        .ok_or_else(shapes)?;
    moa_q8::attention::rotate_pairs(&mut k, w.n_kv_head, w.head_dim, tables.0, tables.1)
        .ok_or_else(shapes)?;
    cache.write(pos, &k, v).ok_or_else(shapes)?;
    let scale = (1.0 / (w.head_dim as f64).sqrt()) as f32;
    let y = moa_q8::attention::attention(cache, &q, w.n_head, pos, scale).ok_or_else(shapes)?;
    let out = layer.out.forward(&y, t)?;
    Tensor::from_vec(out, (1, t, w.hidden), &Device::Cpu)
}
