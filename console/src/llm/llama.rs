//! The llama decoder the embedded planner runs (SmolLM2 is one), over candle's
//! kernels, shaped for decoding one token at a time on a small CPU:
//!
//! - the quantized matmuls that read the same input run as one (q, k and v;
//!   gate and up), so each step has fewer parallel regions to start and join;
//! - the KV cache is written in place, each KV head once per query head that
//!   reads it, so a step neither concatenates the cache anew nor repeats it
//!   per query head: it reads it where it lies;
//! - a constrained step asks for the logits of the tokens the grammar allows
//!   only, which for most steps is a few rows of the 49,152-row output matrix;
//! - the Q8_0 products are `moa_q8`'s, which read a weight row once for all
//!   the rows of the input (a prompt, a drafted run of tokens);
//! - [`Model::forward_each`] reads a drafted run of tokens in one pass, each
//!   token attending as its own step would (the embedded provider keeps the
//!   run while greedy decoding picks it, [`Model::truncate`] forgets the rest).
//!
//! Every element is computed by the same candle kernel on the same operands,
//! laid out alike, as in `candle_transformers::models::quantized_llama` (a
//! quantized row's dot product does not depend on the rows beside it; each
//! head's attention is the same matrix product). That matters more than it
//! seems: the activations are quantized to 8 bits before each matmul, so a
//! difference in the last bit of an attention score (grouping the query heads
//! of a KV head into one product gives one) can move a value across a rounding
//! step and the logits by tenths a few tokens later. So greedy decoding picks
//! the same tokens; `tests/plan_embedded.rs` compares the logits bit for bit.

use candle_core::quantized::{gguf_file, GgmlDType, QMatMul, QStorage, QTensor};
use candle_core::{DType, Device, IndexOp, Module, Result, Tensor};
use std::borrow::Cow;
use std::sync::Arc;

/// Positions the rotary tables cover: the longest prompt and reply together.
pub const MAX_POSITIONS: usize = 4096;

/// A quantized weight matrix: ours where it is Q8_0 and the CPU has AVX2
/// (`moa_q8`: the weights read once for all the input's rows, the same bits),
/// else candle's.
enum Linear {
    Q8(moa_q8::Q8Matrix),
    Candle(QMatMul),
}

impl Linear {
    fn new(t: QTensor) -> Result<Linear> {
        if t.dtype() == GgmlDType::Q8_0 {
            let (rows, cols) = t.shape().dims2()?;
            if let Some(m) = moa_q8::Q8Matrix::new(t.data()?.into_owned(), rows, cols) {
                return Ok(Linear::Q8(m));
            }
        }
        Ok(Linear::Candle(QMatMul::from_qtensor(t)?))
    }

    /// `x` (`[.., cols]`) times the matrix transposed: `[.., rows]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        match self {
            Linear::Candle(m) => m.forward(x),
            Linear::Q8(m) => {
                let dims = x.dims().to_vec();
                let m_rows = x.elem_count() / m.cols();
                let lhs = x.flatten_all()?.to_vec1::<f32>()?;
                let out = m.matmul(&lhs, m_rows).ok_or_else(|| {
                    candle_core::Error::Msg(format!(
                        "a product of {dims:?} with a matrix of {} columns",
                        m.cols()
                    ))
                })?;
                let mut shape = dims;
                if let Some(last) = shape.last_mut() {
                    *last = m.rows();
                }
                Tensor::from_vec(out, shape, &Device::Cpu)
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

    /// Each part's output for `x`.
    fn forward(&self, x: &Tensor) -> Result<Vec<Tensor>> {
        let Some(fused) = &self.fused else {
            return self.parts.iter().map(|p| p.forward(x)).collect();
        };
        let all = fused.forward(x)?;
        let last = all.rank() - 1;
        let mut at = 0;
        self.widths
            .iter()
            .map(|&w| {
                let part = all.narrow(last, at, w);
                at += w;
                part
            })
            .collect()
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
    output: QMatMul,
    output_rows: Option<OutputRows>,
    hidden: usize,
    vocab: usize,
    n_head: usize,
    n_kv_head: usize,
    head_dim: usize,
    eps: f32,
    cos: Tensor,
    sin: Tensor,
    neg_inf: Tensor,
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
        let (cos, sin) = rotary_tables(rope_dim, freq_base)?;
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
        let output = QMatMul::from_qtensor(output_q)?;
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
            neg_inf: Tensor::new(f32::NEG_INFINITY, device)?,
        })
    }

    pub fn vocab(&self) -> usize {
        self.vocab
    }
}

/// cos and sin of every position's rotation angles, `[MAX_POSITIONS, dim / 2]`.
fn rotary_tables(dim: usize, freq_base: f32) -> Result<(Tensor, Tensor)> {
    let theta: Vec<f32> = (0..dim)
        .step_by(2)
        .map(|i| 1f32 / freq_base.powf(i as f32 / dim as f32))
        .collect();
    let n = theta.len();
    let theta = Tensor::new(theta.as_slice(), &Device::Cpu)?;
    let angles = Tensor::arange(0, MAX_POSITIONS as u32, &Device::Cpu)?
        .to_dtype(DType::F32)?
        .reshape((MAX_POSITIONS, 1))?
        .matmul(&theta.reshape((1, n))?)?;
    Ok((angles.cos()?, angles.sin()?))
}

/// How a pass's tokens attend: the prompt's in one masked product, a
/// draft's one token at a time.
#[derive(Clone, Copy)]
enum Attention {
    Masked,
    PerToken,
}

/// One layer's keys and values, `[1, n_head, capacity, head_dim]` (each KV
/// head repeated for the query heads that read it), of which the first `len`
/// positions are written.
struct Cache {
    k: Tensor,
    v: Tensor,
}

/// A model at a position: the shared weights and its own KV cache.
pub struct Model {
    w: Arc<Weights>,
    cache: Vec<Cache>,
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
        self.with_capacity((self.len + room).min(MAX_POSITIONS))
    }

    /// A copy whose cache holds `capacity` positions (at least those read).
    fn with_capacity(&self, capacity: usize) -> Result<Model> {
        let capacity = capacity.max(self.len);
        let w = &self.w;
        let shape = (1, w.n_head, capacity, w.head_dim);
        let cache = (0..w.layers.len())
            .map(|i| {
                let k = Tensor::zeros(shape, DType::F32, &Device::Cpu)?;
                let v = Tensor::zeros(shape, DType::F32, &Device::Cpu)?;
                if self.len > 0 {
                    let old = &self.cache[i];
                    k.slice_set(&old.k.narrow(2, 0, self.len)?.contiguous()?, 2, 0)?;
                    v.slice_set(&old.v.narrow(2, 0, self.len)?.contiguous()?, 2, 0)?;
                }
                Ok(Cache { k, v })
            })
            .collect::<Result<_>>()?;
        Ok(Model {
            w: self.w.clone(),
            cache,
            capacity,
            len: self.len,
        })
    }

    /// Room for `more` positions after those read: the cache grows by doubling.
    pub fn reserve(&mut self, more: usize) -> Result<()> {
        let need = self.len + more;
        if need > MAX_POSITIONS {
            candle_core::bail!(
                "{need} positions are more than the model's {MAX_POSITIONS} (a shorter prompt or a lower max_tokens)"
            );
        }
        if need > self.capacity {
            let capacity = need.max(self.capacity * 2).min(MAX_POSITIONS);
            *self = self.with_capacity(capacity)?;
        }
        Ok(())
    }

    /// Reads `tokens` after the positions read so far; the hidden state after
    /// the last of them, normalised, `[1, hidden]`: [`Model::logits`] of it.
    pub fn forward(&mut self, tokens: &[u32]) -> Result<Tensor> {
        let x = self.read(tokens, Attention::Masked)?;
        x.i((.., tokens.len() - 1, ..))
    }

    /// Reads `tokens` as if one step each (the same bits as `forward` of one
    /// token after another, each reading only the keys before it), in one
    /// pass over the weights; the normalised hidden state after each of them.
    /// What a drafted run of tokens is verified with.
    pub fn forward_each(&mut self, tokens: &[u32]) -> Result<Vec<Tensor>> {
        let x = self.read(tokens, Attention::PerToken)?;
        (0..tokens.len()).map(|i| x.i((.., i, ..))).collect()
    }

    /// Forgets the positions from `len` on (a rejected draft's), as if they
    /// had never been read.
    pub fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }

    /// The normalised hidden states after `tokens`, `[1, t, hidden]`.
    fn read(&mut self, tokens: &[u32], how: Attention) -> Result<Tensor> {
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
        let how = match how {
            Attention::Masked if t > 1 => Some(causal_mask(t, pos)?),
            _ => None,
        };
        for (layer, cache) in w.layers.iter().zip(&self.cache) {
            let h = candle_nn::ops::rms_norm(&x, &layer.attn_norm, w.eps)?;
            let attn = self.attention(&w, layer, cache, &h, pos, how.as_ref())?;
            let x1 = (attn + &x)?;
            let h = candle_nn::ops::rms_norm(&x1, &layer.ffn_norm, w.eps)?;
            let gu = layer.gate_up.forward(&h)?;
            let ff = layer
                .down
                .forward(&(candle_nn::ops::silu(&gu[0])? * &gu[1])?)?;
            x = (ff + x1)?;
        }
        self.len += t;
        candle_nn::ops::rms_norm(&x, &w.norm, w.eps)
    }

    fn attention(
        &self,
        w: &Weights,
        layer: &Layer,
        cache: &Cache,
        h: &Tensor,
        pos: usize,
        mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let t = h.dim(1)?;
        let (nh, nkv, hd) = (w.n_head, w.n_kv_head, w.head_dim);
        let qkv = layer.qkv.forward(h)?;
        let heads = |x: &Tensor, n: usize| {
            x.contiguous()?
                .reshape((1, t, n, hd))?
                .transpose(1, 2)?
                .contiguous()
        };
        let cos = w.cos.narrow(0, pos, t)?;
        let sin = w.sin.narrow(0, pos, t)?;
        let q = candle_nn::rotary_emb::rope_i(&heads(&qkv[0], nh)?, &cos, &sin)?;
        let k = candle_nn::rotary_emb::rope_i(&heads(&qkv[1], nkv)?, &cos, &sin)?;
        let v = heads(&qkv[2], nkv)?;
        cache.k.slice_set(&repeat_heads(&k, nh / nkv)?, 2, pos)?;
        cache.v.slice_set(&repeat_heads(&v, nh / nkv)?, 2, pos)?;
        let scale = (hd as f64).sqrt();
        let y = match mask {
            // The prompt: one product over every position, the causal mask.
            Some(mask) => {
                let keys = cache.k.narrow(2, 0, pos + t)?;
                let values = cache.v.narrow(2, 0, pos + t)?;
                let att = (q.matmul(&keys.t()?)? / scale)?;
                let mask = mask.broadcast_as(att.shape())?;
                let att = mask.where_cond(&w.neg_inf.broadcast_as(att.shape())?, &att)?;
                candle_nn::ops::softmax_last_dim(&att)?.matmul(&values)?
            }
            // One token at a time, each over the keys up to its own: the
            // products a single step computes, shape for shape.
            None => {
                let step = |i: usize, q: &Tensor| {
                    let keys = cache.k.narrow(2, 0, pos + i + 1)?;
                    let values = cache.v.narrow(2, 0, pos + i + 1)?;
                    let att = (q.matmul(&keys.t()?)? / scale)?;
                    candle_nn::ops::softmax_last_dim(&att)?.matmul(&values)
                };
                if t == 1 {
                    step(0, &q)?
                } else {
                    let each = (0..t)
                        .map(|i| step(i, &q.narrow(2, i, 1)?.contiguous()?))
                        .collect::<Result<Vec<_>>>()?;
                    Tensor::cat(&each, 2)?
                }
            }
        };
        let y = y.transpose(1, 2)?.reshape((1, t, w.hidden))?;
        layer.out.forward(&y)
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
        let all = match &rows {
            Some(m) => m.forward(hidden)?,
            None => w.output.forward(hidden)?,
        };
        let all = all.squeeze(0)?.to_dtype(DType::F32)?.to_vec1::<f32>()?;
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

/// `x`'s heads, each `n` times in a row: `[1, h, len, d]` to `[1, h * n, len, d]`.
fn repeat_heads(x: &Tensor, n: usize) -> Result<Tensor> {
    if n == 1 {
        return Ok(x.clone());
    }
    let (b, h, len, d) = x.dims4()?;
    Tensor::cat(&vec![x; n], 2)?.reshape((b, h * n, len, d))
}

/// 1 where query `i` (at `pos + i`) may not see key `j`: `[t, pos + t]`.
fn causal_mask(t: usize, pos: usize) -> Result<Tensor> {
    let mask: Vec<u8> = (0..t)
        .flat_map(|i| (0..pos + t).map(move |j| u8::from(j > pos + i)))
        .collect();
    Tensor::from_slice(&mask, (t, pos + t), &Device::Cpu)
}
