//! Re-runs recorded exchanges in order, refusing a request that differs from the
//! one recorded (the session diverged) instead of answering it wrongly.

use super::{LlmError, Provider, Reply, Request};
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

/// One recorded call: which model, what was asked, what came back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Exchange {
    pub model: String,
    pub request: Request,
    pub reply: Reply,
}

pub struct Replay {
    name: String,
    exchanges: Vec<Exchange>,
    next: Mutex<usize>,
}

impl Replay {
    /// Replays the exchanges recorded for model `name`, in order.
    pub fn new(name: &str, all: &[Exchange]) -> Replay {
        Replay {
            name: name.into(),
            exchanges: all.iter().filter(|e| e.model == name).cloned().collect(),
            next: Mutex::new(0),
        }
    }
}

impl Provider for Replay {
    fn name(&self) -> &str {
        &self.name
    }

    fn complete_with(&self, req: &Request, _: &super::Progress) -> Result<Reply, LlmError> {
        let mut next = self.next.lock().unwrap_or_else(|e| e.into_inner());
        let Some(ex) = self.exchanges.get(*next) else {
            return Err(LlmError::Replay(format!(
                "model {}: all {} recorded exchanges are used up",
                self.name,
                self.exchanges.len()
            )));
        };
        if !ex.request.same_call(req) {
            return Err(LlmError::Replay(format!(
                "model {}: call {} differs from the recording (the session diverged)",
                self.name,
                *next + 1
            )));
        }
        *next += 1;
        Ok(ex.reply.clone())
    }
}
