//! How fast a run's clock goes against the wall's: checked once, where the
//! number is read (the config, a flag, a kept run), and carried as a value the
//! executor can trust.

/// The factors a real-time run accepts besides 0 (the simulated clock): a
/// hundredth of real time to a hundred times it. Outside them a period becomes
/// a duration that overflows or a loop that never sleeps.
pub const TIME_SCALES: std::ops::RangeInclusive<f64> = 0.01..=100.0;

/// 0: the simulated clock, as fast as the plugins answer; otherwise the wall
/// clock at that factor (1: real time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeScale(f64);

impl TimeScale {
    pub const SIMULATED: TimeScale = TimeScale(0.0);
    pub const REAL: TimeScale = TimeScale(1.0);

    /// `v` as a time scale, or what to give instead (the accepted range); the
    /// caller names where the value came from.
    pub fn new(v: f64) -> Result<TimeScale, String> {
        if v == 0.0 || TIME_SCALES.contains(&v) {
            Ok(TimeScale(v))
        } else {
            Err(format!(
                "use 0 (the simulated clock, as fast as possible) or a factor from {} to {} (1 is real time)",
                TIME_SCALES.start(),
                TIME_SCALES.end()
            ))
        }
    }

    pub fn get(self) -> f64 {
        self.0
    }

    pub fn is_simulated(self) -> bool {
        self.0 == 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_and_the_range_are_time_scales_and_nothing_else_is() {
        for ok in [0.0, 0.01, 1.0, 100.0] {
            assert_eq!(TimeScale::new(ok).map(TimeScale::get), Ok(ok));
        }
        for bad in [-1.0, 0.001, 100.5, 1e20, f64::NAN, f64::INFINITY] {
            let why = TimeScale::new(bad).unwrap_err();
            assert!(why.starts_with("use 0"), "{bad}: {why}");
        }
        assert!(TimeScale::SIMULATED.is_simulated() && !TimeScale::REAL.is_simulated());
    }
}
