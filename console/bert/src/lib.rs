//! A BERT encoder forward pass for CPU inference: what the sentence embedders
//! run (the console's node similarity, `moa_console::metrics::similarity`, and
//! the offline expert, `plugins/expert-facts`). Its own crate so that the
//! expert needs neither the console nor candle's model zoo.
//!
//! Why not candle's `BertModel` (which computes the same function and is kept as
//! the anchor in the console's `benches/metrics.rs`): for node phrases of ~8 tokens its time goes
//! into padding, per-op allocation, a scalar erf and its thread barrier rather than
//! into the matmuls; this pass packs the sequences of a batch without padding, fuses
//! bias and residual into the matmul, and leaves the threads to the caller (one
//! batch per core), which is what makes 1,000 phrases/s on two cores (see
//! docs/benchmarks.md). Packing is exact: a padded key gets probability 0 under
//! BERT's additive mask, and padded rows are excluded from mean pooling.
//!
//! Matrix products are `gemm`'s (the kernels candle uses), single-threaded here.

use safetensors::{Dtype, SafeTensors};
use serde::Deserialize;

#[derive(Debug, thiserror::Error)]
pub enum BertError {
    #[error("config.json: {0}")]
    Config(String),
    #[error("model.safetensors: {0}")]
    Weights(String),
    #[error("token id {id} is outside the vocabulary ({vocab} entries)")]
    Token { id: u32, vocab: usize },
    #[error("a sequence of {len} tokens is longer than the {max} positions the model has")]
    TooLong { len: usize, max: usize },
}

/// The fields of a Hugging Face BERT `config.json` this pass depends on.
#[derive(Debug, Clone, Deserialize)]
pub struct BertConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub hidden_act: String,
    pub max_position_embeddings: usize,
    pub type_vocab_size: usize,
    pub layer_norm_eps: f64,
    #[serde(default = "absolute")]
    pub position_embedding_type: String,
}

fn absolute() -> String {
    "absolute".into()
}

impl BertConfig {
    pub fn parse(text: &str) -> Result<BertConfig, BertError> {
        let c: BertConfig =
            serde_json::from_str(text).map_err(|e| BertError::Config(e.to_string()))?;
        // Exact erf GELU and absolute positions are what this pass implements; the
        // tanh approximation or relative positions would silently change embeddings.
        if c.hidden_act != "gelu" {
            return Err(BertError::Config(format!(
                "hidden_act {:?} is not supported (only \"gelu\")",
                c.hidden_act
            )));
        }
        if c.position_embedding_type != "absolute" {
            return Err(BertError::Config(format!(
                "position_embedding_type {:?} is not supported (only \"absolute\")",
                c.position_embedding_type
            )));
        }
        if c.type_vocab_size == 0 || c.hidden_size == 0 {
            return Err(BertError::Config(
                "hidden_size and type_vocab_size must be at least 1".into(),
            ));
        }
        if c.num_attention_heads == 0 || !c.hidden_size.is_multiple_of(c.num_attention_heads) {
            return Err(BertError::Config(format!(
                "hidden_size {} is not a multiple of num_attention_heads {}",
                c.hidden_size, c.num_attention_heads
            )));
        }
        Ok(c)
    }
}

struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

/// A dense layer stored input-major (`w[i * out + o]`), so `y = x·w + b` is one
/// row-major product.
struct Linear {
    w: Vec<f32>,
    b: Vec<f32>,
    inputs: usize,
    outputs: usize,
}

struct Layer {
    qkv: Linear,
    attention_out: Linear,
    attention_norm: Norm,
    up: Linear,
    down: Linear,
    output_norm: Norm,
}

pub struct Bert {
    config: BertConfig,
    word: Vec<f32>,
    position: Vec<f32>,
    token_type0: Vec<f32>,
    embedding_norm: Norm,
    layers: Vec<Layer>,
}

/// Reads the tensors of one safetensors file, with or without the `bert.` prefix.
struct Tensors<'a>(SafeTensors<'a>);

impl Tensors<'_> {
    fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, BertError> {
        let prefixed = format!("bert.{name}");
        let view = self
            .0
            .tensor(name)
            .or_else(|_| self.0.tensor(&prefixed))
            .map_err(|_| BertError::Weights(format!("tensor {name} is missing")))?;
        if view.dtype() != Dtype::F32 {
            return Err(BertError::Weights(format!(
                "tensor {name} is {:?}, expected F32",
                view.dtype()
            )));
        }
        if view.shape() != shape {
            return Err(BertError::Weights(format!(
                "tensor {name} has shape {:?}, expected {shape:?}",
                view.shape()
            )));
        }
        Ok(view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    fn norm(&self, name: &str, size: usize) -> Result<Norm, BertError> {
        Ok(Norm {
            gamma: self.get(&format!("{name}.weight"), &[size])?,
            beta: self.get(&format!("{name}.bias"), &[size])?,
        })
    }

    /// PyTorch stores `[out, in]`; several `[out_k, in]` blocks become one
    /// input-major layer with their outputs side by side.
    fn linear(&self, names: &[&str], inputs: usize, outputs: usize) -> Result<Linear, BertError> {
        let total = outputs * names.len();
        let mut w = vec![0f32; inputs * total];
        let mut b = Vec::with_capacity(total);
        for (k, name) in names.iter().enumerate() {
            let torch = self.get(&format!("{name}.weight"), &[outputs, inputs])?;
            for o in 0..outputs {
                for i in 0..inputs {
                    w[i * total + k * outputs + o] = torch[o * inputs + i];
                }
            }
            b.extend(self.get(&format!("{name}.bias"), &[outputs])?);
        }
        Ok(Linear {
            w,
            b,
            inputs,
            outputs: total,
        })
    }
}

impl Bert {
    pub fn load(config: BertConfig, safetensors: &[u8]) -> Result<Bert, BertError> {
        let t = Tensors(
            SafeTensors::deserialize(safetensors).map_err(|e| BertError::Weights(e.to_string()))?,
        );
        let h = config.hidden_size;
        let inter = config.intermediate_size;
        let layers = (0..config.num_hidden_layers)
            .map(|l| {
                let p = format!("encoder.layer.{l}");
                let s = format!("{p}.attention.self");
                Ok(Layer {
                    qkv: t.linear(
                        &[
                            &format!("{s}.query"),
                            &format!("{s}.key"),
                            &format!("{s}.value"),
                        ],
                        h,
                        h,
                    )?,
                    attention_out: t.linear(&[&format!("{p}.attention.output.dense")], h, h)?,
                    attention_norm: t.norm(&format!("{p}.attention.output.LayerNorm"), h)?,
                    up: t.linear(&[&format!("{p}.intermediate.dense")], h, inter)?,
                    down: t.linear(&[&format!("{p}.output.dense")], inter, h)?,
                    output_norm: t.norm(&format!("{p}.output.LayerNorm"), h)?,
                })
            })
            .collect::<Result<Vec<_>, BertError>>()?;
        let token_types = t.get(
            "embeddings.token_type_embeddings.weight",
            &[config.type_vocab_size, h],
        )?;
        Ok(Bert {
            word: t.get("embeddings.word_embeddings.weight", &[config.vocab_size, h])?,
            position: t.get(
                "embeddings.position_embeddings.weight",
                &[config.max_position_embeddings, h],
            )?,
            token_type0: token_types[..h].to_vec(),
            embedding_norm: t.norm("embeddings.LayerNorm", h)?,
            layers,
            config,
        })
    }

    /// Mean-pooled, unit-length embeddings of tokenized sequences (all token type
    /// 0, no padding), computed together on the calling thread.
    pub fn embed(&self, sequences: &[&[u32]]) -> Result<Vec<Vec<f32>>, BertError> {
        let h = self.config.hidden_size;
        let mut offsets = Vec::with_capacity(sequences.len() + 1);
        offsets.push(0usize);
        for s in sequences {
            if s.len() > self.config.max_position_embeddings {
                return Err(BertError::TooLong {
                    len: s.len(),
                    max: self.config.max_position_embeddings,
                });
            }
            offsets.push(offsets[offsets.len() - 1] + s.len());
        }
        let rows = offsets[sequences.len()];
        let mut x = vec![0f32; rows * h];
        for (s, seq) in sequences.iter().enumerate() {
            for (p, &id) in seq.iter().enumerate() {
                let id = id as usize;
                if id >= self.config.vocab_size {
                    return Err(BertError::Token {
                        id: id as u32,
                        vocab: self.config.vocab_size,
                    });
                }
                let row = &mut x[(offsets[s] + p) * h..][..h];
                let word = &self.word[id * h..][..h];
                let pos = &self.position[p * h..][..h];
                for (k, v) in row.iter_mut().enumerate() {
                    *v = word[k] + pos[k] + self.token_type0[k];
                }
            }
        }
        let eps = self.config.layer_norm_eps as f32;
        layer_norm(&mut x, h, &self.embedding_norm, eps);
        let mut scratch = Scratch::new(rows, h, self.config.intermediate_size);
        for layer in &self.layers {
            self.layer(layer, &mut x, &offsets, &mut scratch, eps);
        }
        Ok((0..sequences.len())
            .map(|s| mean_unit(&x[offsets[s] * h..offsets[s + 1] * h], h))
            .collect())
    }

    fn layer(&self, l: &Layer, x: &mut Vec<f32>, offsets: &[usize], s: &mut Scratch, eps: f32) {
        let h = self.config.hidden_size;
        let rows = x.len() / h;
        affine(&mut s.qkv, x, &l.qkv, None);
        attention(
            &s.qkv[..rows * 3 * h],
            &mut s.context[..rows * h],
            offsets,
            h,
            self.config.num_attention_heads,
        );
        // x ← LayerNorm(x + context·Wo + bo)
        affine(&mut s.sum, &s.context, &l.attention_out, Some(x));
        layer_norm(&mut s.sum, h, &l.attention_norm, eps);
        std::mem::swap(x, &mut s.sum);
        affine(&mut s.up, x, &l.up, None);
        gelu(&mut s.up[..rows * l.up.outputs]);
        affine(&mut s.sum, &s.up, &l.down, Some(x));
        layer_norm(&mut s.sum, h, &l.output_norm, eps);
        std::mem::swap(x, &mut s.sum);
    }
}

/// Scaled dot-product attention within each sequence (rows `offsets[s]..offsets[s+1]`
/// of `qkv`, each row `[q | k | v]`), head by head.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma"))]
fn attention(qkv: &[f32], context: &mut [f32], offsets: &[usize], h: usize, heads: usize) {
    let d = h / heads;
    let scale = 1.0 / (d as f32).sqrt();
    let mut scores = Vec::new();
    for w in offsets.windows(2) {
        let (start, len) = (w[0], w[1] - w[0]);
        scores.resize(len, 0f32);
        for head in 0..heads {
            let q_at = |i: usize| &qkv[(start + i) * 3 * h + head * d..][..d];
            let k_at = |j: usize| &qkv[(start + j) * 3 * h + h + head * d..][..d];
            let v_at = |j: usize| &qkv[(start + j) * 3 * h + 2 * h + head * d..][..d];
            for i in 0..len {
                let q = q_at(i);
                let mut max = f32::NEG_INFINITY;
                for (j, sc) in scores.iter_mut().enumerate() {
                    *sc = dot(q, k_at(j)) * scale;
                    max = max.max(*sc);
                }
                let mut total = 0f32;
                for sc in scores.iter_mut() {
                    *sc = (*sc - max).exp();
                    total += *sc;
                }
                let out = &mut context[(start + i) * h + head * d..][..d];
                out.fill(0.0);
                for (j, sc) in scores.iter().enumerate() {
                    let p = sc / total;
                    for (o, v) in out.iter_mut().zip(v_at(j)) {
                        *o += p * v;
                    }
                }
            }
        }
    }
}

/// Buffers reused across the layers of one call.
struct Scratch {
    qkv: Vec<f32>,
    context: Vec<f32>,
    sum: Vec<f32>,
    up: Vec<f32>,
}

impl Scratch {
    fn new(rows: usize, h: usize, inter: usize) -> Scratch {
        Scratch {
            qkv: vec![0.0; rows * 3 * h],
            context: vec![0.0; rows * h],
            sum: vec![0.0; rows * h],
            up: vec![0.0; rows * inter],
        }
    }
}

/// `out = input·w + b (+ residual)`, row-major, `rows = input.len() / w.inputs`.
fn affine(out: &mut [f32], input: &[f32], w: &Linear, residual: Option<&[f32]>) {
    let rows = input.len() / w.inputs;
    assert_eq!(input.len(), rows * w.inputs, "input is not whole rows");
    assert!(out.len() >= rows * w.outputs, "output buffer too small");
    assert_eq!(w.w.len(), w.inputs * w.outputs);
    let out = &mut out[..rows * w.outputs];
    for (r, row) in out.chunks_exact_mut(w.outputs).enumerate() {
        row.copy_from_slice(&w.b);
        if let Some(res) = residual {
            for (o, x) in row.iter_mut().zip(&res[r * w.outputs..][..w.outputs]) {
                *o += x;
            }
        }
    }
    if rows == 0 {
        return;
    }
    // SAFETY: the three buffers are row-major with the strides given and the sizes
    // asserted above (out: rows×outputs, input: rows×inputs, w: inputs×outputs), and
    // `out` does not alias the others (it is a distinct &mut).
    unsafe {
        gemm::gemm(
            rows,
            w.outputs,
            w.inputs,
            out.as_mut_ptr(),
            1,
            w.outputs as isize,
            true,
            input.as_ptr(),
            1,
            w.inputs as isize,
            w.w.as_ptr(),
            1,
            w.outputs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Floating-point sums do not vectorise as written (reordering changes the result),
/// so these keep 16 partial sums, one per SIMD lane.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0f32; 16];
    let (a16, b16) = (a.chunks_exact(16), b.chunks_exact(16));
    let tail: f32 = a16
        .remainder()
        .iter()
        .zip(b16.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in a16.zip(b16) {
        for k in 0..16 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

#[inline(always)]
fn sum_by(a: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut lanes = [0f32; 16];
    let a16 = a.chunks_exact(16);
    let tail: f32 = a16.remainder().iter().map(|&x| f(x)).sum();
    for x in a16 {
        for k in 0..16 {
            lanes[k] += f(x[k]);
        }
    }
    lanes.iter().sum::<f32>() + tail
}

#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma"))]
fn layer_norm(x: &mut [f32], h: usize, n: &Norm, eps: f32) {
    for row in x.chunks_exact_mut(h) {
        // Two passes, as PyTorch does: the variance of the centred values.
        let mean = sum_by(row, |v| v) / h as f32;
        let var = sum_by(row, |v| (v - mean) * (v - mean)) / h as f32;
        let inv = 1.0 / (var + eps).sqrt();
        for ((v, g), b) in row.iter_mut().zip(&n.gamma).zip(&n.beta) {
            *v = (*v - mean) * inv * g + b;
        }
    }
}

/// The erf GELU, Hugging Face's "gelu": 0.5·x·(1 + erf(x/√2)).
///
/// erf is Abramowitz & Stegun 7.1.26 (absolute error ≤ 1.5e-7, the formula
/// PyTorch's own vectorised CPU erf uses) over a Cephes-style exp, all branch-free
/// so that the loop vectorises; libm's scalar erff took a quarter of the time.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma"))]
fn gelu(x: &mut [f32]) {
    for v in x {
        *v *= 0.5 * (1.0 + erf(*v * std::f32::consts::FRAC_1_SQRT_2));
    }
}

#[inline(always)]
fn erf(x: f32) -> f32 {
    const P: f32 = 0.327_591_1;
    const A: [f32; 5] = [
        0.254_829_6,
        -0.284_496_74,
        1.421_413_7,
        -1.453_152_1,
        1.061_405_4,
    ];
    let a = x.abs();
    let t = 1.0 / (1.0 + P * a);
    let poly = t * (A[0] + t * (A[1] + t * (A[2] + t * (A[3] + t * A[4]))));
    let y = 1.0 - poly * exp_neg(-a * a);
    y.copysign(x)
}

/// e^x for x ≤ 0 (relative error ~1e-7; clamped at e^-87 ≈ 1.6e-38, which is 0
/// next to the 1 it is subtracted from in erf): Cody–Waite
/// reduction by ln 2, Cephes' expf polynomial, 2^n from the exponent bits.
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    // Adding and subtracting 1.5·2^23 rounds to the nearest integer without a branch.
    const ROUND: f32 = 12_582_912.0;
    let x = x.max(-87.0);
    let shifted = x * std::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    // The integer n also sits in the low mantissa bits of `shifted`; reading it
    // there keeps the loop free of float-to-int conversions.
    let exponent = shifted.to_bits() as i32 - ROUND.to_bits() as i32 + 127;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = 1.987_569_1e-4;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_65;
    let p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    e * f32::from_bits((exponent << 23) as u32)
}

fn mean_unit(rows: &[f32], h: usize) -> Vec<f32> {
    let n = (rows.len() / h).max(1) as f32;
    let mut mean = vec![0f32; h];
    for row in rows.chunks_exact(h) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let norm = mean.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    mean.iter_mut().for_each(|m| *m /= norm);
    mean
}

#[cfg(test)]
mod tests {
    use super::*;
    use safetensors::tensor::TensorView;

    const TINY: &str = r#"{"vocab_size": 11, "hidden_size": 8, "num_hidden_layers": 2,
        "num_attention_heads": 2, "intermediate_size": 16, "hidden_act": "gelu",
        "max_position_embeddings": 6, "type_vocab_size": 2, "layer_norm_eps": 1e-12}"#;

    /// A two-layer BERT with pseudo-random weights, as safetensors bytes.
    fn tiny_weights(skip: Option<&str>) -> Vec<u8> {
        let mut shapes: Vec<(String, Vec<usize>)> = vec![
            ("embeddings.word_embeddings.weight".into(), vec![11, 8]),
            ("embeddings.position_embeddings.weight".into(), vec![6, 8]),
            ("embeddings.token_type_embeddings.weight".into(), vec![2, 8]),
            ("embeddings.LayerNorm.weight".into(), vec![8]),
            ("embeddings.LayerNorm.bias".into(), vec![8]),
        ];
        for l in 0..2 {
            let p = format!("encoder.layer.{l}");
            for (name, shape) in [
                ("attention.self.query", vec![8, 8]),
                ("attention.self.key", vec![8, 8]),
                ("attention.self.value", vec![8, 8]),
                ("attention.output.dense", vec![8, 8]),
                ("intermediate.dense", vec![16, 8]),
                ("output.dense", vec![8, 16]),
            ] {
                shapes.push((format!("{p}.{name}.bias"), vec![shape[0]]));
                shapes.push((format!("{p}.{name}.weight"), shape));
            }
            for norm in ["attention.output.LayerNorm", "output.LayerNorm"] {
                shapes.push((format!("{p}.{norm}.weight"), vec![8]));
                shapes.push((format!("{p}.{norm}.bias"), vec![8]));
            }
        }
        shapes.retain(|(n, _)| Some(n.as_str()) != skip);
        let mut state = 0x2545_f491_u32;
        let data: Vec<Vec<u8>> = shapes
            .iter()
            .map(|(_, shape)| {
                (0..shape.iter().product::<usize>())
                    .flat_map(|_| {
                        state ^= state << 13;
                        state ^= state >> 17;
                        state ^= state << 5;
                        (state as f32 / u32::MAX as f32 - 0.5).to_le_bytes()
                    })
                    .collect()
            })
            .collect();
        let views = shapes.iter().zip(&data).map(|((name, shape), bytes)| {
            (
                name.clone(),
                TensorView::new(Dtype::F32, shape.clone(), bytes).expect("view"),
            )
        });
        safetensors::serialize(views, None).expect("serializes")
    }

    fn tiny() -> Bert {
        Bert::load(
            BertConfig::parse(TINY).expect("config"),
            &tiny_weights(None),
        )
        .expect("loads")
    }

    #[test]
    fn packing_sequences_together_changes_no_embedding() {
        let bert = tiny();
        let seqs: [&[u32]; 3] = [&[1, 4, 2], &[1, 7, 7, 9, 3, 2], &[1, 2]];
        let together = bert.embed(&seqs).expect("embeds");
        assert_eq!(together.len(), 3);
        for (k, seq) in seqs.iter().enumerate() {
            let alone = bert.embed(&[seq]).expect("embeds");
            let norm: f32 = together[k].iter().map(|v| v * v).sum();
            assert!((norm - 1.0).abs() < 1e-5, "unit length, got {norm}");
            for (a, b) in alone[0].iter().zip(&together[k]) {
                assert!((a - b).abs() < 1e-6, "sequence {k}: {a} alone, {b} packed");
            }
        }
        assert_ne!(
            together[0], together[2],
            "different tokens, different vectors"
        );
    }

    #[test]
    fn bad_tokens_and_lengths_are_errors() {
        let bert = tiny();
        let e = bert.embed(&[&[1, 11, 2]]).expect_err("id 11 of 11");
        assert!(e.to_string().contains("token id 11"), "{e}");
        let e = bert.embed(&[&[1; 7]]).expect_err("7 positions of 6");
        assert!(e.to_string().contains("7 tokens"), "{e}");
        assert_eq!(bert.embed(&[]).expect("nothing to do").len(), 0);
    }

    #[test]
    fn a_missing_tensor_or_other_activation_is_named() {
        let config = BertConfig::parse(TINY).expect("config");
        let missing = "encoder.layer.1.output.dense.weight";
        let e = Bert::load(config, &tiny_weights(Some(missing)))
            .err()
            .expect("incomplete");
        assert!(e.to_string().contains(missing), "{e}");
        let e =
            BertConfig::parse(&TINY.replace("\"gelu\"", "\"gelu_new\"")).expect_err("tanh gelu");
        assert!(e.to_string().contains("gelu_new"), "{e}");
    }

    #[test]
    fn the_vectorisable_gelu_agrees_with_libm_erf() {
        let xs: Vec<f32> = (-12_000..=12_000).map(|k| k as f32 * 1e-3).collect();
        let mut ours = xs.clone();
        gelu(&mut ours);
        for (x, g) in xs.iter().zip(&ours) {
            let exact = 0.5 * *x as f64 * (1.0 + libm::erf(*x as f64 / std::f64::consts::SQRT_2));
            let err = (*g as f64 - exact).abs();
            assert!(
                err <= 2e-7 * x.abs().max(1.0) as f64,
                "gelu({x}) = {g}, exact {exact}"
            );
        }
    }

    #[test]
    fn exp_neg_is_exp_down_to_the_clamp() {
        for k in 0..=8_700 {
            let x = -(k as f32) * 0.01;
            let rel = ((exp_neg(x) as f64 - (x as f64).exp()) / (x as f64).exp()).abs();
            assert!(rel < 3e-7, "exp({x}): relative error {rel}");
        }
        assert!(exp_neg(-200.0) < 2e-38, "clamped at e^-87");
        assert_eq!(erf(10.0), 1.0);
        assert_eq!(erf(-10.0), -1.0);
    }
}
