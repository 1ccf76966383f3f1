//! The report over training seeds: runs of one recipe that differ only by their seed (a sweep's
//! `DIR/seed-K`, or any runs whose `train.json` say so) are drawn as one group, as rliable draws
//! them: each seed's score with the group's interquartile mean and its 95 % stratified bootstrap
//! interval, a performance profile (the fraction of runs above each score, with its interval),
//! and learning curves as the interquartile mean across seeds with a band.
//!
//! Every interval draws from a seed tree named after its group, so the report stays a pure
//! function of its runs.

use std::collections::BTreeMap;
use std::path::Path;

use crate::seed::SeedTree;
use crate::stats::{Estimate, OverSeeds, fraction_above, iqm, stratified_bootstrap};

/// Resamples behind the scores' intervals (as `vsn table`'s).
const RESAMPLES: usize = crate::stats::DEFAULT_RESAMPLES;
/// Resamples behind each point of a band (a learning curve's update, a profile's threshold).
const BAND_RESAMPLES: usize = 2_000;
/// The thresholds of a performance profile: 0 to 1 in steps of 0.01.
const PROFILE_STEPS: usize = 100;

/// Where a training run sits among seeds: the recipe it was trained by (its configuration
/// without the seed), its seed group's name and its seed.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct SeedOf {
    /// The configuration without its seed.
    pub recipe: serde_json::Value,
    /// The seed group's name (a sweep's folder).
    pub group: String,
    /// The training seed.
    pub seed: u64,
}

/// The training run at `dir` as a member of its seed group (`None` if it is not one, or this
/// vsn was built without training).
pub(super) fn seed_of_training_run(dir: &Path) -> Option<SeedOf> {
    #[cfg(feature = "train")]
    {
        let config = crate::train::read_manifest(dir).ok()?.config;
        Some(SeedOf { recipe: config.recipe(), group: crate::train::seed_group_name(dir), seed: config.seed })
    }
    #[cfg(not(feature = "train"))]
    {
        let _ = dir;
        None
    }
}

/// The training run a policy checkpoint (`RUN/checkpoints/update-N.safetensors`) came from, as
/// a member of its seed group; `None` for a model file or a checkpoint whose run is not there.
pub(super) fn seed_of_checkpoint(checkpoint: &str) -> Option<SeedOf> {
    let run = Path::new(checkpoint).parent()?.parent()?;
    seed_of_training_run(run)
}

/// What the section over seeds reads of an evaluation run.
#[derive(Clone, Debug)]
pub(super) struct EvalScores {
    /// The training run its policy came from, if any.
    pub seed_of: Option<SeedOf>,
    /// The policy's action selection.
    pub mode: String,
    /// The test set and its fingerprint (what makes runs comparable) and the evaluation's seed.
    pub testset: String,
    pub fingerprint: String,
    pub eval_seed: u64,
    /// Episodes played.
    pub episodes: usize,
    /// Success rate, the stop rule's SPL (keyed `spl_key`) and steps per episode.
    pub success: f64,
    pub spl: f64,
    pub spl_key: &'static str,
    pub spe: f64,
}

/// A group of evaluations of one recipe's seeds, the same way on the same episodes.
pub(super) struct EvalGroup {
    /// The seed group's name.
    pub name: String,
    pub mode: String,
    pub testset: String,
    /// Episodes per seed.
    pub episodes: usize,
    /// The training seeds, in the order of the measures' `per_seed`.
    pub seeds: Vec<u64>,
    pub success: OverSeeds,
    pub spl: OverSeeds,
    pub spl_key: &'static str,
    pub spe: OverSeeds,
    /// The success rate's performance profile: threshold and the fraction of seeds above it,
    /// with its interval.
    pub profile: Vec<(f64, Estimate)>,
}

/// The groups of two or more evaluations of one recipe's seeds, in the order their first
/// members appear.
pub(super) fn eval_groups(runs: &[EvalScores]) -> Vec<EvalGroup> {
    let mut groups: Vec<(serde_json::Value, Vec<&EvalScores>)> = Vec::new();
    for r in runs {
        let Some(of) = &r.seed_of else { continue };
        let key = serde_json::json!([of.recipe, of.group, r.mode, r.fingerprint]);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    groups
        .into_iter()
        .filter(|(_, members)| members.len() >= 2)
        .map(|(_, members)| {
            let first = members[0];
            let name = first.seed_of.as_ref().map_or_else(String::new, |s| s.group.clone());
            let tree = OverSeeds::tree(first.eval_seed);
            // Each training seed's score: its mean over the evaluation seeds it was played under.
            let per_seed = crate::stats::by_seed(members.iter().copied(), |r| r.seed_of.as_ref().map_or(0, |s| s.seed));
            let seeds: Vec<u64> = per_seed.iter().map(|(k, _)| *k).collect();
            let measure = |key: &str, value: fn(&EvalScores) -> f64| {
                let per_seed = per_seed
                    .iter()
                    .map(|(_, runs)| crate::stats::mean(&runs.iter().map(|r| value(r)).collect::<Vec<f64>>()))
                    .collect();
                OverSeeds::of(per_seed, RESAMPLES, &tree.child(key))
            };
            let success = measure("success", |r| r.success);
            let profile = (0..=PROFILE_STEPS)
                .map(|k| {
                    let threshold = k as f64 / PROFILE_STEPS as f64;
                    let strata = std::slice::from_ref(&success.per_seed);
                    let above = |s: &[f64]| fraction_above(s, threshold);
                    (threshold, stratified_bootstrap(strata, above, BAND_RESAMPLES, 0.95, &tree.child("profile")))
                })
                .collect();
            EvalGroup {
                mode: first.mode.clone(),
                testset: first.testset.clone(),
                episodes: first.episodes,
                spl: measure("spl", |r| r.spl),
                spl_key: first.spl_key,
                spe: measure("spe", |r| r.spe),
                success,
                profile,
                name,
                seeds,
            }
        })
        .collect()
}

/// One training run's learning curve: env steps and a value per update.
pub(super) struct RunCurve<'a> {
    pub name: &'a str,
    pub seed_of: Option<&'a SeedOf>,
    pub points: Vec<(f64, f64)>,
}

/// A curve as the chart draws it: a run's line, or a group's interquartile mean across seeds
/// with its 95 % band (at each update the runs share; env steps averaged over them).
pub(super) struct Curve {
    pub name: String,
    pub line: Vec<(f64, f64)>,
    /// Env steps and the band's two ends; empty for a single run.
    pub band: Vec<(f64, f64, f64)>,
}

/// The curves of `runs` (of one measure): groups of two or more seeds of one recipe as one
/// band each, other runs as their own lines, in the order their first members appear.
pub(super) fn curves(runs: &[RunCurve], measure: &str) -> Vec<Curve> {
    let mut order: Vec<(Option<serde_json::Value>, Vec<&RunCurve>)> = Vec::new();
    for r in runs {
        let key = r.seed_of.map(|s| serde_json::json!([s.recipe, s.group]));
        match order.iter_mut().find(|(k, _)| key.is_some() && *k == key) {
            Some((_, members)) => members.push(r),
            None => order.push((key, vec![r])),
        }
    }
    order
        .into_iter()
        .map(|(_, members)| match members.as_slice() {
            [one] => Curve { name: one.name.to_string(), line: one.points.clone(), band: Vec::new() },
            _ => band_of(&members, measure),
        })
        .collect()
}

/// A seed group's curve: at each update all its runs reached, the IQM across seeds and its band.
fn band_of(members: &[&RunCurve], measure: &str) -> Curve {
    let group = members[0].seed_of.map_or_else(String::new, |s| s.group.clone());
    let tree = SeedTree::new(0).child("report").child(&group).child(measure);
    let updates = members.iter().map(|r| r.points.len()).min().unwrap_or(0);
    let mut by_update: BTreeMap<usize, (f64, Estimate)> = BTreeMap::new();
    for u in 0..updates {
        let values: Vec<f64> = members.iter().map(|r| r.points[u].1).filter(|v| v.is_finite()).collect();
        if values.is_empty() {
            continue;
        }
        let x = members.iter().map(|r| r.points[u].0).sum::<f64>() / members.len() as f64;
        let at = tree.child(&u.to_string());
        by_update.insert(u, (x, stratified_bootstrap(&[values], iqm, BAND_RESAMPLES, 0.95, &at)));
    }
    Curve {
        name: format!("{group} (IQM of {} seeds, 95 % band)", members.len()),
        line: by_update.values().map(|(x, e)| (*x, e.value)).collect(),
        band: by_update.values().map(|(x, e)| (*x, e.low, e.high)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scores(group: &str, seed: u64, mode: &str, success: f64) -> EvalScores {
        EvalScores {
            seed_of: Some(SeedOf { recipe: serde_json::json!({"updates": 3}), group: group.to_string(), seed }),
            mode: mode.to_string(),
            testset: "vsn-s2".to_string(),
            fingerprint: "f".to_string(),
            eval_seed: 0,
            episodes: 10,
            success,
            spl: success / 2.0,
            spl_key: "spl",
            spe: 20.0,
        }
    }

    #[test]
    fn evaluations_group_by_recipe_and_mode_and_need_two_seeds() {
        let runs = [
            scores("a", 0, "argmax", 0.2),
            scores("a", 1, "argmax", 0.6),
            scores("a", 0, "sample", 0.5),
            scores("a", 2, "argmax", 0.4),
        ];
        let groups = eval_groups(&runs);
        assert_eq!(groups.len(), 1, "the one sample run is no group");
        let g = &groups[0];
        assert_eq!((g.name.as_str(), g.mode.as_str(), g.seeds.clone()), ("a", "argmax", vec![0, 1, 2]));
        assert_eq!(g.success.per_seed, vec![0.2, 0.6, 0.4]);
        // The profile starts at every seed above 0 and ends at none above 1, falling.
        assert_eq!(g.profile.first().unwrap().1.value, 1.0);
        assert_eq!(g.profile.last().unwrap().1.value, 0.0);
        assert!(g.profile.windows(2).all(|w| w[1].1.value <= w[0].1.value));
        let again = eval_groups(&runs);
        assert_eq!(again[0].profile, g.profile, "the same draws");
    }

    #[test]
    fn a_seed_group_is_one_band_and_a_lone_run_its_own_line() {
        let of = |seed| SeedOf { recipe: serde_json::json!({}), group: "sweep".to_string(), seed };
        let (a, b) = (of(0), of(1));
        let runs = [
            RunCurve { name: "seed-0", seed_of: Some(&a), points: vec![(100.0, 0.0), (200.0, 0.5), (300.0, 1.0)] },
            RunCurve { name: "alone", seed_of: None, points: vec![(90.0, 0.3)] },
            RunCurve { name: "seed-1", seed_of: Some(&b), points: vec![(110.0, 0.2), (210.0, 0.7)] },
        ];
        let curves = curves(&runs, "success");
        assert_eq!(curves.len(), 2);
        let band = &curves[0];
        assert_eq!(band.line.len(), 2, "the updates both seeds reached");
        assert_eq!(band.line[0], (105.0, 0.1));
        assert!(band.band.iter().all(|&(_, lo, hi)| lo <= hi));
        assert!(band.name.contains("2 seeds"), "{}", band.name);
        assert_eq!((curves[1].name.as_str(), curves[1].band.len()), ("alone", 0));
    }
}
