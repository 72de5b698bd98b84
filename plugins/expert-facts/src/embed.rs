//! Sentence embeddings with all-MiniLM-L6-v2 (the model `eval similarity` uses,
//! from the files `make models` unpacks), run by the console's BERT encoder
//! (`moa-bert`, the same pass `eval similarity` runs): WordPiece tokens truncated
//! at 256, mean pooling over the tokens, L2 normalisation, as sentence-transformers
//! does it.

use moa_bert::{Bert, BertConfig};
use std::path::Path;
use tokenizers::{Tokenizer, TruncationParams};

/// sentence-transformers' `max_seq_length` for this model.
const MAX_TOKENS: usize = 256;

pub struct Embedder {
    model: Bert,
    tokenizer: Tokenizer,
}

impl Embedder {
    /// Loads `dir` (model.safetensors, tokenizer.json, config.json); the error
    /// names the file.
    pub fn load(dir: &Path) -> Result<Embedder, String> {
        let file = |f: &str| dir.join(f);
        let fail = |f: &str, e: &dyn std::fmt::Display| format!("{}: {e}", file(f).display());
        let config_text =
            std::fs::read_to_string(file("config.json")).map_err(|e| fail("config.json", &e))?;
        let config = BertConfig::parse(&config_text).map_err(|e| fail("config.json", &e))?;
        let mut tokenizer =
            Tokenizer::from_file(file("tokenizer.json")).map_err(|e| fail("tokenizer.json", &e))?;
        tokenizer
            .with_truncation(Some(TruncationParams {
                max_length: MAX_TOKENS,
                ..TruncationParams::default()
            }))
            .map_err(|e| fail("tokenizer.json", &e))?;
        tokenizer.with_padding(None);
        let weights =
            std::fs::read(file("model.safetensors")).map_err(|e| fail("model.safetensors", &e))?;
        let model = Bert::load(config, &weights).map_err(|e| fail("model.safetensors", &e))?;
        Ok(Embedder { model, tokenizer })
    }

    /// The unit-length embedding of `text`.
    pub fn embed(&self, text: &str) -> Result<Vec<f32>, String> {
        let enc = self
            .tokenizer
            .encode(text, true)
            .map_err(|e| format!("tokenizing {text:?}: {e}"))?;
        self.model
            .embed(&[enc.get_ids()])
            .map_err(|e| format!("embedding {text:?}: {e}"))?
            .pop()
            .ok_or_else(|| format!("embedding {text:?}: no vector came back"))
    }
}

/// The cosine of two unit vectors.
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
