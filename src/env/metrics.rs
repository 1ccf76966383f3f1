//! Summaries over episodes in the paper's format: mean ± sample standard deviation.

use serde::Serialize;

use super::EpisodeResult;

/// Mean and sample standard deviation (ddof 1, as pandas' `describe()`); `std` is `None`
/// for fewer than two values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Stat {
    /// The mean.
    pub mean: f64,
    /// The sample standard deviation.
    pub std: Option<f64>,
}

impl Stat {
    /// Mean and sample std of `values` (summed in order, so the result is reproducible).
    pub fn of(values: &[f64]) -> Stat {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.len() > 1)
            .then(|| (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)).sqrt());
        Stat { mean, std }
    }

    /// `mean ± std` with two decimals, as the paper's tables print it.
    pub fn display(&self) -> String {
        match self.std {
            Some(std) => format!("{:.2} ± {:.2}", self.mean, std),
            None => format!("{:.2}", self.mean),
        }
    }
}

/// The paper's table metrics plus SPL and DTG over a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Number of episodes.
    pub episodes: usize,
    /// Success rate (the reference's success flag).
    pub success: Stat,
    /// Steps per episode.
    pub spe: Stat,
    /// Episode reward.
    pub reward: Stat,
    /// Success weighted by path length.
    pub spl: Stat,
    /// Distance to goal (the success region) at the end.
    pub dtg: Stat,
}

impl Summary {
    /// Summarises episode results, in the given order.
    pub fn of(results: &[EpisodeResult]) -> Summary {
        let stat = |f: fn(&EpisodeResult) -> f64| Stat::of(&results.iter().map(f).collect::<Vec<_>>());
        Summary {
            episodes: results.len(),
            success: stat(|r| f64::from(u8::from(r.success))),
            spe: stat(|r| r.steps as f64),
            reward: stat(|r| r.reward),
            spl: stat(|r| r.spl),
            dtg: stat(|r| r.dtg),
        }
    }
}
