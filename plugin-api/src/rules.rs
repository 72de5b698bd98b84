//! The rules the host applies to what a plugin returns, shared so that a
//! plugin's own tests apply the same ones (`testing::Harness` does).

use crate::types::{ActionChunk, Verdict};

/// A chunk must be H ≥ 1 rows of D finite targets, D the robot's joint count;
/// the console fails the node on anything else before a row reaches the robot.
pub fn validate_chunk(c: &ActionChunk, dof: usize) -> Result<(), String> {
    if c.horizon == 0 {
        return Err("malformed action chunk: horizon 0".into());
    }
    if c.dof as usize != dof {
        return Err(format!(
            "malformed action chunk: {} joints per row for a {dof}-joint robot",
            c.dof
        ));
    }
    let want = c.horizon as usize * dof;
    if c.targets.len() != want {
        return Err(format!(
            "malformed action chunk: {} values for {} × {dof}",
            c.targets.len(),
            c.horizon
        ));
    }
    if let Some(i) = c.targets.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "malformed action chunk: value {i} is {}",
            c.targets[i]
        ));
    }
    Ok(())
}

/// A condition node succeeds only on `Holds`: "does not hold" and "uncertain"
/// both fail it (a fallback or retry above decides what happens next).
pub fn condition_succeeds(v: Verdict) -> bool {
    v == Verdict::Holds
}
