//! Results with their uncertainty: the interquartile mean over training seeds and its
//! stratified bootstrap interval, the probability of improvement between two groups of runs
//! (as rliable computes them: Agarwal et al., "Deep RL at the Edge of the Statistical
//! Precipice", NeurIPS 2021), and the paired tests that the same seeded test episodes allow:
//! an exact McNemar test on successes and a paired bootstrap interval on a measure's difference.
//!
//! Every resampling draws from a [`SeedTree`] stream, so an interval is the same bytes on every
//! machine and thread count.

use crate::seed::{Draws, SeedTree};

/// Resamples an interval takes unless told otherwise (rliable's default is 50,000; 10,000 keep
/// the interval's ends within about 0.005 of it on 5 to 10 seeds).
pub const DEFAULT_RESAMPLES: usize = 10_000;

/// A point estimate with its interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The estimate on the data as it is.
    pub value: f64,
    /// The interval's lower end.
    pub low: f64,
    /// The interval's upper end.
    pub high: f64,
}

/// The interquartile mean of `scores`: the mean of the middle half, a quarter of the values
/// (rounded down) cut from each end after sorting, as `scipy.stats.trim_mean(scores, 0.25)`;
/// NaN for no scores.
pub fn iqm(scores: &[f64]) -> f64 {
    let mut sorted = scores.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = scores.len() / 4;
    mean(&sorted[cut..sorted.len() - cut])
}

/// The mean of `values` (NaN for none).
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 }
}

/// The `q` quantile of sorted `values` with linear interpolation between order statistics
/// (numpy's default `percentile` method).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = q * (sorted.len() - 1) as f64;
    let (below, frac) = (at.floor() as usize, at - at.floor());
    match sorted.get(below + 1) {
        Some(next) => sorted[below] + frac * (next - sorted[below]),
        None => sorted[below],
    }
}

/// The percentile interval of `stats` at `confidence` (e.g. 0.95): its (1 − c)/2 and (1 + c)/2
/// quantiles.
fn percentile_interval(mut stats: Vec<f64>, confidence: f64) -> (f64, f64) {
    stats.sort_by(f64::total_cmp);
    let tail = (1.0 - confidence) / 2.0;
    (quantile(&stats, tail), quantile(&stats, 1.0 - tail))
}

/// `statistic` of `strata` (each stratum the scores of its runs: a test set's, a task's) with
/// a stratified bootstrap percentile interval: each resample draws every stratum's runs with
/// replacement from that stratum alone (rliable's `StratifiedBootstrap`), `resamples` times, from
/// the stream of `seeds`.
pub fn stratified_bootstrap(
    strata: &[Vec<f64>],
    statistic: impl Fn(&[f64]) -> f64,
    resamples: usize,
    confidence: f64,
    seeds: &SeedTree,
) -> Estimate {
    let all: Vec<f64> = strata.iter().flatten().copied().collect();
    let mut rng = seeds.child("stratified-bootstrap").stream();
    let mut drawn = Vec::with_capacity(all.len());
    let stats: Vec<f64> = (0..resamples)
        .map(|_| {
            drawn.clear();
            for stratum in strata.iter().filter(|s| !s.is_empty()) {
                drawn.extend((0..stratum.len()).map(|_| stratum[rng.randint(stratum.len() as u32) as usize]));
            }
            statistic(&drawn)
        })
        .collect();
    let (low, high) = percentile_interval(stats, confidence);
    Estimate { value: statistic(&all), low, high }
}

/// A measure over training seeds: each seed's score, their mean, and their interquartile mean
/// with its 95 % stratified bootstrap interval (one stratum: the seeds).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct OverSeeds {
    /// Each seed's score, in the order given.
    pub per_seed: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// Their interquartile mean.
    pub iqm: f64,
    /// The interval's lower end.
    pub low: f64,
    /// The interval's upper end.
    pub high: f64,
}

impl OverSeeds {
    /// Where every table's and report's intervals over seeds draw from, for evaluations under
    /// evaluation seed `eval_seed` (a measure's interval from its child named by its key), so
    /// `vsn table` and `vsn report` print the same interval.
    pub fn tree(eval_seed: u64) -> SeedTree {
        SeedTree::new(eval_seed).child("table")
    }

    /// The scores `per_seed` over seeds, the interval from `resamples` resamples drawn from `seeds`.
    pub fn of(per_seed: Vec<f64>, resamples: usize, seeds: &SeedTree) -> OverSeeds {
        let Estimate { value, low, high } =
            stratified_bootstrap(std::slice::from_ref(&per_seed), iqm, resamples, 0.95, seeds);
        OverSeeds { mean: mean(&per_seed), iqm: value, low, high, per_seed }
    }
}

/// `items` grouped by their training seed (`seed_of`), the groups in the order their seeds first
/// appear: what a table or a report over seeds averages within (one seed's evaluations under
/// several evaluation seeds).
pub fn by_seed<T>(items: impl IntoIterator<Item = T>, seed_of: impl Fn(&T) -> u64) -> Vec<(u64, Vec<T>)> {
    let mut groups: Vec<(u64, Vec<T>)> = Vec::new();
    for item in items {
        let k = seed_of(&item);
        match groups.iter_mut().find(|(seed, _)| *seed == k) {
            Some((_, members)) => members.push(item),
            None => groups.push((k, vec![item])),
        }
    }
    groups
}

/// The fraction of `scores` above `threshold`: one point of a performance profile (rliable's
/// run-score distribution); NaN for no scores.
pub fn fraction_above(scores: &[f64], threshold: f64) -> f64 {
    mean(&scores.iter().map(|&s| f64::from(u8::from(s > threshold))).collect::<Vec<f64>>())
}

/// The probability that a run of `x` scores higher than a run of `y` (ties count half): the
/// Mann-Whitney U statistic over all pairs, divided by their number (rliable's
/// `probability_of_improvement` on one task).
pub fn probability_of_improvement(x: &[f64], y: &[f64]) -> f64 {
    if x.is_empty() || y.is_empty() {
        return f64::NAN;
    }
    let wins: f64 = x
        .iter()
        .flat_map(|a| {
            y.iter().map(move |b| {
                if a > b {
                    1.0
                } else if a == b {
                    0.5
                } else {
                    0.0
                }
            })
        })
        .sum();
    wins / (x.len() * y.len()) as f64
}

/// [`probability_of_improvement`] with a bootstrap percentile interval: `x` and `y` each
/// resampled with replacement, independently.
pub fn probability_of_improvement_interval(
    x: &[f64],
    y: &[f64],
    resamples: usize,
    confidence: f64,
    seeds: &SeedTree,
) -> Estimate {
    let mut rng = seeds.child("probability-of-improvement").stream();
    let mut draw = |values: &[f64]| -> Vec<f64> {
        (0..values.len()).map(|_| values[rng.randint(values.len() as u32) as usize]).collect()
    };
    let stats: Vec<f64> = (0..resamples)
        .map(|_| {
            let (a, b) = (draw(x), draw(y));
            probability_of_improvement(&a, &b)
        })
        .collect();
    let (low, high) = percentile_interval(stats, confidence);
    Estimate { value: probability_of_improvement(x, y), low, high }
}

/// The exact McNemar test of paired successes: `only_a` episodes that A solved and B did not,
/// `only_b` the other way round. Returns the two-sided p-value of the binomial test of
/// `only_a` in `only_a + only_b` trials at probability 1/2, as `scipy.stats.binomtest` computes
/// it (the outcomes no more likely than the one seen; 1 when no episode differs).
pub fn mcnemar_exact(only_a: u64, only_b: u64) -> f64 {
    let n = only_a + only_b;
    if n == 0 {
        return 1.0;
    }
    // ln C(n, k) − n ln 2 for every k, from running sums of logarithms.
    let ln_factorial: Vec<f64> = std::iter::once(0.0)
        .chain((1..=n).scan(0.0, |acc, i| {
            *acc += (i as f64).ln();
            Some(*acc)
        }))
        .collect();
    let ln_pmf = |k: u64| {
        ln_factorial[n as usize]
            - ln_factorial[k as usize]
            - ln_factorial[(n - k) as usize]
            - n as f64 * std::f64::consts::LN_2
    };
    let seen = ln_pmf(only_a);
    // scipy's relative tolerance for outcomes as likely as the one seen.
    let bound = seen + (1.0 + 1e-7f64).ln();
    let p: f64 = (0..=n).map(ln_pmf).filter(|&l| l <= bound).map(f64::exp).sum();
    p.min(1.0)
}

/// The mean of `a[i] - b[i]` over paired values with a paired bootstrap percentile interval:
/// each resample draws the same pairs from both, with replacement.
pub fn paired_difference(a: &[f64], b: &[f64], resamples: usize, confidence: f64, seeds: &SeedTree) -> Estimate {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    stratified_bootstrap(&[d], mean, resamples, confidence, &seeds.child("paired"))
}

/// One evaluation's episodes as a comparison reads them: from a table row (`vsn eval --json
/// --per-episode`, a golden's evaluation file, a recorded run's rows).
#[derive(Clone, Debug, PartialEq)]
pub struct Scores {
    /// What the scores are of (a path, a golden's mode).
    pub name: String,
    /// The test set and its fingerprint.
    pub testset: String,
    /// The test set's fingerprint: two evaluations pair episode by episode only on the same one.
    pub fingerprint: String,
    /// The SPL measure the row reports (`spl`, or `spl_oracle` under a house's oracle stop).
    pub spl_key: String,
    /// Each episode's success.
    pub success: Vec<bool>,
    /// Each episode's SPL (the row's `spl_key`).
    pub spl: Vec<f64>,
    /// Each episode's steps.
    pub steps: Vec<f64>,
}

impl Scores {
    /// The scores of the table row `row` (which must list its episodes), named `name`.
    pub fn of_row(name: &str, row: &serde_json::Value) -> Result<Scores, String> {
        let text = |key: &str| row.get(key).and_then(serde_json::Value::as_str).map(str::to_string);
        let episodes = row.get("per_episode").and_then(serde_json::Value::as_array).ok_or_else(|| {
            format!("{name}: no per-episode rows (accepted: vsn eval --json --per-episode output, a golden's evaluation, a recorded run)")
        })?;
        let spl_key = text("spl_shown").unwrap_or_else(|| "spl".to_string());
        let mut scores = Scores {
            name: name.to_string(),
            testset: text("testset").ok_or_else(|| format!("{name}: no testset"))?,
            fingerprint: text("fingerprint").ok_or_else(|| format!("{name}: no fingerprint"))?,
            spl_key,
            success: Vec::with_capacity(episodes.len()),
            spl: Vec::with_capacity(episodes.len()),
            steps: Vec::with_capacity(episodes.len()),
        };
        for (k, e) in episodes.iter().enumerate() {
            let number = |key: &str| {
                e.get(key)
                    .and_then(serde_json::Value::as_f64)
                    .ok_or_else(|| format!("{name}: episode {k} has no {key}"))
            };
            scores.success.push(
                e.get("success")
                    .and_then(serde_json::Value::as_bool)
                    .ok_or_else(|| format!("{name}: episode {k} has no success"))?,
            );
            scores.spl.push(number(&scores.spl_key)?);
            scores.steps.push(number("steps")?);
        }
        Ok(scores)
    }

    /// The success rate.
    pub fn success_rate(&self) -> f64 {
        mean(&self.success.iter().map(|&s| f64::from(u8::from(s))).collect::<Vec<_>>())
    }
}

/// Two evaluations (or groups of them, one per training seed) compared on the same test
/// episodes.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// The test set both played, and its fingerprint.
    pub testset: String,
    /// Its fingerprint.
    pub fingerprint: String,
    /// Episodes paired.
    pub episodes: usize,
    /// Evaluations on each side (training seeds, when a side is a group).
    pub runs: [usize; 2],
    /// The success rate of each side (the mean over its runs).
    pub success: [f64; 2],
    /// The SPL measure compared.
    pub spl_key: String,
    /// Episode pairs (run by run) that only A solved, and only B.
    pub discordant: [u64; 2],
    /// The exact McNemar test's two-sided p-value on those pairs.
    pub mcnemar_p: f64,
    /// A − B in success rate, SPL and steps per episode, with paired bootstrap intervals over
    /// the episodes (each side's per-episode mean over its runs).
    pub success_difference: Estimate,
    /// A − B in SPL.
    pub spl_difference: Estimate,
    /// A − B in steps per episode.
    pub steps_difference: Estimate,
    /// The probability that a run of A scores a higher success rate than a run of B, with its
    /// bootstrap interval (when both sides have two runs or more).
    pub probability_of_improvement: Option<Estimate>,
    /// The interval's confidence.
    pub confidence: f64,
}

impl Comparison {
    /// Compares `a` with `b`, each one evaluation or one per training seed, all on the same test
    /// set; the k-th runs of the two sides are paired for the McNemar test. Refuses evaluations of
    /// other test sets or episode counts.
    pub fn of(a: &[Scores], b: &[Scores], resamples: usize, seeds: &SeedTree) -> Result<Comparison, String> {
        let confidence = 0.95;
        let first = a.first().or(b.first()).ok_or("nothing to compare")?;
        if a.is_empty() || b.is_empty() {
            return Err("each side needs one evaluation or more".to_string());
        }
        for s in a.iter().chain(b) {
            if s.fingerprint != first.fingerprint || s.success.len() != first.success.len() {
                return Err(format!(
                    "{} played {} ({} episodes, fingerprint {}), {} played {} ({} episodes, fingerprint {}): a paired comparison needs the same test episodes",
                    first.name,
                    first.testset,
                    first.success.len(),
                    &first.fingerprint[..first.fingerprint.len().min(12)],
                    s.name,
                    s.testset,
                    s.success.len(),
                    &s.fingerprint[..s.fingerprint.len().min(12)]
                ));
            }
            if s.spl_key != first.spl_key {
                return Err(format!(
                    "{} reports {}, {} reports {}: another stop rule",
                    first.name, first.spl_key, s.name, s.spl_key
                ));
            }
        }
        let n = first.success.len();
        let per_episode = |side: &[Scores], f: &dyn Fn(&Scores, usize) -> f64| -> Vec<f64> {
            (0..n).map(|i| mean(&side.iter().map(|s| f(s, i)).collect::<Vec<_>>())).collect()
        };
        let success = |s: &Scores, i: usize| f64::from(u8::from(s.success[i]));
        let difference = |f: &dyn Fn(&Scores, usize) -> f64, label: &str| {
            paired_difference(&per_episode(a, f), &per_episode(b, f), resamples, confidence, &seeds.child(label))
        };
        let mut discordant = [0u64; 2];
        for (x, y) in a.iter().zip(b) {
            for (p, q) in x.success.iter().zip(&y.success) {
                match (p, q) {
                    (true, false) => discordant[0] += 1,
                    (false, true) => discordant[1] += 1,
                    _ => {}
                }
            }
        }
        let rates = |side: &[Scores]| side.iter().map(Scores::success_rate).collect::<Vec<_>>();
        let probability_of_improvement = (a.len() >= 2 && b.len() >= 2).then(|| {
            probability_of_improvement_interval(&rates(a), &rates(b), resamples, confidence, &seeds.child("seeds"))
        });
        Ok(Comparison {
            testset: first.testset.clone(),
            fingerprint: first.fingerprint.clone(),
            episodes: n,
            runs: [a.len(), b.len()],
            success: [mean(&rates(a)), mean(&rates(b))],
            spl_key: first.spl_key.clone(),
            discordant,
            mcnemar_p: mcnemar_exact(discordant[0], discordant[1]),
            success_difference: difference(&success, "success"),
            spl_difference: difference(&|s, i| s.spl[i], "spl"),
            steps_difference: difference(&|s, i| s.steps[i], "steps"),
            probability_of_improvement,
            confidence,
        })
    }

    /// One line saying what the data can tell and what it cannot.
    pub fn verdict(&self) -> String {
        let [da, db] = self.discordant;
        let d = &self.success_difference;
        let significant = self.mcnemar_p < 0.05 && (d.low > 0.0 || d.high < 0.0);
        let better = if d.value > 0.0 { "A" } else { "B" };
        let mut line = if da + db == 0 {
            "A and B succeed on exactly the same episodes: the test set cannot tell them apart".to_string()
        } else if significant {
            let pairs = self.runs[0].min(self.runs[1]);
            let plays = if pairs > 1 {
                format!(" ({pairs} pairs of runs: {} paired plays)", pairs * self.episodes)
            } else {
                String::new()
            };
            format!(
                "{better} succeeds more often on these {} episodes{plays} (McNemar p = {:.2e}, success difference {:+.3} [{:+.3}, {:+.3}])",
                self.episodes, self.mcnemar_p, d.value, d.low, d.high
            )
        } else {
            format!(
                "the test set cannot tell A and B apart in success (McNemar p = {:.3}, difference {:+.3} [{:+.3}, {:+.3}])",
                self.mcnemar_p, d.value, d.low, d.high
            )
        };
        match (&self.probability_of_improvement, self.runs) {
            (Some(p), [x, y]) => {
                let seeds = if p.low > 0.5 {
                    "A's training recipe beats B's across seeds"
                } else if p.high < 0.5 {
                    "B's training recipe beats A's across seeds"
                } else {
                    "across seeds neither recipe is shown better"
                };
                line +=
                    &format!("; {seeds} (P(A > B) = {:.2} [{:.2}, {:.2}] over {x} × {y} runs)", p.value, p.low, p.high);
            }
            _ => {
                line += "; one run a side says nothing of the training seeds' spread (compare groups of seeds for that)"
            }
        }
        line
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interquartile_mean_cuts_a_quarter_from_each_end() {
        assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0]), 2.5);
        // 8 values: 2 cut from each end.
        assert_eq!(iqm(&[100.0, 0.0, 3.0, 4.0, 5.0, 6.0, -100.0, 7.0]), 4.5);
        // 5 values: 1 cut from each end (scipy's trim_mean rounds the cut down).
        assert_eq!(iqm(&[0.1, 0.5, 0.9, 0.7, 0.3]), 0.5);
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn quantiles_interpolate_as_numpy_does() {
        let sorted = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(quantile(&sorted, 0.0), 1.0);
        assert_eq!(quantile(&sorted, 1.0), 8.0);
        // numpy.percentile([1, 2, 4, 8], 50) = 3.0; 25 → 1.75.
        assert_eq!(quantile(&sorted, 0.5), 3.0);
        assert_eq!(quantile(&sorted, 0.25), 1.75);
    }

    #[test]
    fn mcnemar_matches_the_binomial_test_by_hand() {
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        // binomtest(0, 5): 2 × 0.5^5 = 0.0625.
        assert!((mcnemar_exact(0, 5) - 0.0625).abs() < 1e-12);
        // binomtest(1, 11): 2 × (1 + 11) / 2048.
        assert!((mcnemar_exact(1, 10) - 24.0 / 2048.0).abs() < 1e-12);
        assert_eq!(mcnemar_exact(10, 1), mcnemar_exact(1, 10));
        // A large count stays finite: binomtest(400, 1000) is about 2.7e-10.
        let p = mcnemar_exact(400, 600);
        assert!(p > 1e-10 && p < 1e-9, "{p}");
    }

    #[test]
    fn a_performance_profile_counts_the_runs_above_each_threshold() {
        let scores = [0.1, 0.5, 0.5, 0.9];
        assert_eq!(fraction_above(&scores, 0.0), 1.0);
        assert_eq!(fraction_above(&scores, 0.5), 0.25, "strictly above");
        assert_eq!(fraction_above(&scores, 0.4), 0.75);
        assert_eq!(fraction_above(&scores, 1.0), 0.0);
        assert!(fraction_above(&[], 0.5).is_nan());
    }

    #[test]
    fn a_measure_over_seeds_is_its_seeds_iqm_with_an_interval() {
        let m = OverSeeds::of(vec![0.07, 0.18, 0.16, 0.17, 0.15], 2_000, &SeedTree::new(0));
        // The middle three of five: (0.15 + 0.16 + 0.17) / 3.
        assert!((m.iqm - 0.16).abs() < 1e-12 && (m.mean - 0.146).abs() < 1e-12, "{m:?}");
        assert!(m.low <= m.iqm && m.iqm <= m.high && m.low >= 0.07 && m.high <= 0.18, "{m:?}");
        assert_eq!(m, OverSeeds::of(m.per_seed.clone(), 2_000, &SeedTree::new(0)), "the same draws");
    }

    #[test]
    fn the_probability_of_improvement_counts_pairs_and_ties() {
        assert_eq!(probability_of_improvement(&[1.0, 2.0], &[0.0, 3.0]), 0.5);
        assert_eq!(probability_of_improvement(&[1.0], &[1.0]), 0.5);
        assert_eq!(probability_of_improvement(&[2.0, 3.0], &[1.0]), 1.0);
    }

    #[test]
    fn a_bootstrap_is_seeded_and_brackets_its_estimate() {
        let seeds = SeedTree::new(0);
        let scores = vec![vec![0.78, 0.84, 0.61, 0.9, 0.72]];
        let a = stratified_bootstrap(&scores, iqm, 2_000, 0.95, &seeds);
        let b = stratified_bootstrap(&scores, iqm, 2_000, 0.95, &seeds);
        assert_eq!(a, b, "the same draws");
        assert!(a.low <= a.value && a.value <= a.high && a.low < a.high, "{a:?}");
        assert!(a.low >= 0.61 && a.high <= 0.9);
        // Another seed draws other resamples (seen on a statistic of many distinct values).
        let many = vec![(0..40).map(|i| f64::from((i * 37) % 40) / 40.0 + f64::from(i) * 1e-4).collect::<Vec<f64>>()];
        let x = stratified_bootstrap(&many, mean, 2_000, 0.95, &seeds);
        let y = stratified_bootstrap(&many, mean, 2_000, 0.95, &SeedTree::new(1));
        assert_eq!(x.value, y.value);
        assert_ne!((x.low, x.high), (y.low, y.high), "another seed, other draws");
        // Identical values give a point interval.
        let flat = stratified_bootstrap(&[vec![0.5; 6]], mean, 500, 0.95, &seeds);
        assert_eq!((flat.low, flat.value, flat.high), (0.5, 0.5, 0.5));
    }

    #[test]
    fn a_paired_difference_resamples_pairs() {
        let seeds = SeedTree::new(3);
        let a = [1.0, 1.0, 0.0, 1.0, 0.0, 1.0];
        let d = paired_difference(&a, &a, 1_000, 0.95, &seeds);
        assert_eq!((d.low, d.value, d.high), (0.0, 0.0, 0.0), "a policy against itself");
        let b = [0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let d = paired_difference(&a, &b, 1_000, 0.95, &seeds);
        assert!((d.value - 2.0 / 6.0).abs() < 1e-12 && d.low >= 0.0 && d.high <= 1.0, "{d:?}");
    }
}
