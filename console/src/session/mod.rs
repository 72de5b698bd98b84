//! The session store: one SQLite file per lab (WAL), holding every question, who
//! answered it, every answer and its confirmation, every tree version and every
//! LLM exchange (never a key), each committed before anything depends on it.

mod store;

pub use store::{default_path, AnswerRow, SessionRow, Store, StoreError};
