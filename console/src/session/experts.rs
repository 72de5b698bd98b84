//! The cascade's experts as plugin instances, each called on its worker thread:
//! the dialogue's `Experts` port over the plugins' workers.

use crate::dialogue::run::Experts;
use crate::dialogue::Question;
use crate::plugins::Worker;
use moa_plugin_api::abi_stable::std_types::{RResult, RVec};
use moa_plugin_api::{ExpertBox, ExpertRequest};
use std::time::Duration;

pub struct PluginExperts {
    pub experts: Vec<(String, Worker<ExpertBox>)>,
    pub budget: Duration,
}

impl Experts for PluginExperts {
    fn names(&self) -> Vec<String> {
        self.experts.iter().map(|(n, _)| n.clone()).collect()
    }

    fn ask(&mut self, k: usize, residual: &[Question], context: &str) -> Result<String, String> {
        let (_, worker) = self
            .experts
            .get_mut(k)
            .ok_or_else(|| format!("no expert number {k}"))?;
        let request = ExpertRequest {
            questions: residual
                .iter()
                .map(|q| moa_plugin_api::Question {
                    label: q.label.as_str().into(),
                    text: q.text.as_str().into(),
                })
                .collect::<RVec<_>>(),
            context: context.into(),
        };
        match worker.call("answer", self.budget, move |e| e.answer(request)) {
            Ok(RResult::ROk(reply)) => Ok(reply.process.to_string()),
            Ok(RResult::RErr(e)) => Err(e.to_string()),
            Err(e) => Err(e.to_string()),
        }
    }
}
