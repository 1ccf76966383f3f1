//! Habitat's ObjectNav measures per episode (`ecosystem.md` §5, `objectnav.md` §4).

use super::StopRule;

/// One episode's measures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HouseEpisodeResult {
    /// Steps taken (SPE over a set).
    pub steps: usize,
    /// Sum of step rewards.
    pub reward: f64,
    /// Success under the run's stop rule.
    pub success: bool,
    /// Whether the distance to the goal ever fell to the success distance (the oracle stop).
    pub oracle_success: bool,
    /// Habitat's SPL: `S · d₀ / max(d₀, p)` with S the STOP-based success (0 without STOP).
    pub spl: f64,
    /// `max(0, 1 − d_T / d₀) · d₀ / max(d₀, p)`; needs no STOP.
    pub soft_spl: f64,
    /// SPL with the oracle's success and the path length at the oracle's stop.
    pub spl_oracle: f64,
    /// Final geodesic distance to the nearest view point (DTG), in metres.
    pub dtg: f64,
    /// Euclidean length of the path travelled, in metres.
    pub path_length: f64,
    /// Geodesic start distance d₀, in metres.
    pub geodesic: f64,
    /// Forward steps cut short by contact.
    pub collisions: usize,
}

/// Success weighted by path length for a path of `p` metres when the shortest is `d0`.
fn weighted(success: bool, d0: f64, p: f64) -> f64 {
    if success && d0 > 0.0 { d0 / d0.max(p) } else { 0.0 }
}

/// What an episode did, as the env saw it: the input of [`HouseEpisodeResult::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeTrace {
    /// Geodesic start distance d₀.
    pub d0: f64,
    /// Path length so far.
    pub path_length: f64,
    /// Distance to the goal now.
    pub dtg: f64,
    /// Success under the stop rule.
    pub success: bool,
    /// The stop rule.
    pub stop: StopRule,
    /// Path length when the distance first fell to the success distance, if it did.
    pub oracle_path: Option<f64>,
    /// Steps taken.
    pub steps: usize,
    /// Reward so far.
    pub reward: f64,
    /// Forward steps cut short.
    pub collisions: usize,
}

impl HouseEpisodeResult {
    /// The measures of a trace. Habitat's `spl` counts only STOP-based success, so it is 0
    /// under the oracle rule; `spl_oracle` is what the oracle's stop would give under either.
    pub fn new(t: EpisodeTrace) -> Self {
        let ratio = if t.d0 > 0.0 { t.d0 / t.d0.max(t.path_length) } else { 0.0 };
        let soft = if t.d0 > 0.0 { (1.0 - t.dtg / t.d0).max(0.0) } else { 0.0 };
        HouseEpisodeResult {
            steps: t.steps,
            reward: t.reward,
            success: t.success,
            oracle_success: t.oracle_path.is_some(),
            spl: weighted(t.success && t.stop == StopRule::Action, t.d0, t.path_length),
            soft_spl: soft * ratio,
            spl_oracle: t.oracle_path.map_or(0.0, |q| weighted(true, t.d0, q)),
            dtg: t.dtg,
            path_length: t.path_length,
            geodesic: t.d0,
            collisions: t.collisions,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(stop: StopRule, success: bool, oracle_path: Option<f64>) -> EpisodeTrace {
        EpisodeTrace {
            d0: 4.0,
            path_length: 5.0,
            dtg: 1.0,
            success,
            stop,
            oracle_path,
            steps: 30,
            reward: 0.0,
            collisions: 0,
        }
    }

    #[test]
    fn habitat_formulas() {
        // STOP-based success: SPL = d0 / max(d0, p) = 4 / 5; SoftSPL = (1 - 1/4) · 4/5.
        let r = HouseEpisodeResult::new(EpisodeTrace { dtg: 0.1, ..trace(StopRule::Action, true, Some(4.5)) });
        assert_eq!(r.spl, 0.8);
        assert!((r.soft_spl - (1.0 - 0.1 / 4.0) * 0.8).abs() < 1e-15);
        assert_eq!(r.spl_oracle, 4.0 / 4.5);
        // The oracle rule: Habitat's SPL stays 0 without STOP; spl_oracle carries it.
        let r = HouseEpisodeResult::new(trace(StopRule::Oracle, true, Some(3.0)));
        assert_eq!((r.spl, r.spl_oracle, r.oracle_success), (0.0, 1.0, true));
        // Failure: SoftSPL still rewards progress; a path shorter than d0 is capped at 1.
        let r = HouseEpisodeResult::new(trace(StopRule::Action, false, None));
        assert_eq!((r.spl, r.spl_oracle), (0.0, 0.0));
        assert_eq!(r.soft_spl, 0.75 * 0.8);
        let r = HouseEpisodeResult::new(EpisodeTrace {
            path_length: 2.0,
            dtg: 5.0,
            ..trace(StopRule::Action, false, None)
        });
        assert_eq!(r.soft_spl, 0.0);
    }
}
