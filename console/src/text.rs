//! Text helpers every room uses, in a leaf that imports nothing of the crate:
//! the plugin API's "did you mean" for a name close to a known one (so plugins
//! say it the same way) and its helpers for text from outside (printable, cut
//! to a length, numbers as a person reads them).

pub use moa_plugin_api::diagnostics::{
    cut, did_you_mean, is_unsafe_char, number, printable, suggestions, terminal, with_did_you_mean,
};
