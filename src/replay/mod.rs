//! Replay, for any task: re-execute a recorded run through the code path that recorded it and
//! check every step ([`replay`]); diff two runs, or a run and a golden file, record by record
//! without re-executing ([`diff`]). Rows are compared first and only what differs is formatted.

use rayon::prelude::*;
use serde::Serialize;

use crate::record::{Golden, GoldenEpisode, RecordError, Run, Side, golden_of, read_committed};
use crate::task::{EpisodeRecord, PolicyStep, RunSettings, StepRecord, Task, content_hash, external_choices};

/// Where a replay or diff first found a difference.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// Episode index.
    pub episode: i64,
    /// Step within the episode (`None` for an episode-level field).
    pub step: Option<i64>,
    /// The field that differs.
    pub field: String,
    /// The recorded (or left-hand) value.
    pub expected: String,
    /// The re-executed (or right-hand) value.
    pub got: String,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.step {
            Some(s) => write!(
                f,
                "episode {} step {}: {} expected {} got {}",
                self.episode, s, self.field, self.expected, self.got
            ),
            None => write!(f, "episode {}: {} expected {} got {}", self.episode, self.field, self.expected, self.got),
        }
    }
}

/// The result of verifying a run by re-execution.
#[derive(Clone, Debug, Serialize)]
pub struct VerifyReport {
    /// Episodes checked.
    pub episodes: usize,
    /// Steps checked.
    pub steps: usize,
    /// The first difference, if any.
    pub divergence: Option<Divergence>,
    /// The run's content hash as recorded in the manifest.
    pub recorded_content_hash: Option<String>,
    /// The content hash of the re-executed episodes.
    pub replayed_content_hash: String,
    /// The actions were taken from the record (an external agent's run: its policy cannot be
    /// re-run), so the replay checks the world, not the policy.
    pub actions_from_record: bool,
}

/// The first step at which two episodes' rows differ: the task's fields, then (within
/// `tolerance`) a policy's probabilities and value and the embeddings, then the length.
fn first_step_divergence<T: Task>(episode: i64, a: &[T::Step], b: &[T::Step], tolerance: f32) -> Option<Divergence> {
    let at = |s: &T::Step, field: String, expected: String, got: String| Divergence {
        episode,
        step: Some(s.frame_index()),
        field,
        expected,
        got,
    };
    for (sa, sb) in a.iter().zip(b) {
        if sa == sb {
            continue;
        }
        if let Some(d) = T::first_difference(sa, sb) {
            return Some(at(sa, d.field, d.expected, d.got));
        }
        if policy_differs(sa.policy(), sb.policy(), tolerance) {
            let describe = |p: Option<PolicyStep>| {
                p.map_or("none".to_string(), |p| format!("probs {:?} value {:?}", p.probs, p.value))
            };
            return Some(at(sa, "policy".into(), describe(sa.policy()), describe(sb.policy())));
        }
        let (ea, eb) = (sa.embedding().unwrap_or(&[]), sb.embedding().unwrap_or(&[]));
        let worst = if ea.len() == eb.len() {
            ea.iter().zip(eb).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
        } else {
            f32::INFINITY
        };
        if worst > tolerance || worst.is_nan() {
            return Some(at(
                sa,
                "observation.embedding".into(),
                format!("{} values", ea.len()),
                format!("{} values, largest difference {worst:e}", eb.len()),
            ));
        }
    }
    (a.len() != b.len()).then(|| Divergence {
        episode,
        step: Some(a.len().min(b.len()) as i64),
        field: "length".to_string(),
        expected: a.len().to_string(),
        got: b.len().to_string(),
    })
}

/// Whether two policy outputs differ by more than `tolerance` (0: bit for bit; two NaN values,
/// a policy that gave no value, are the same).
fn policy_differs(a: Option<PolicyStep>, b: Option<PolicyStep>, tolerance: f32) -> bool {
    let differs =
        |x: f32, y: f32| !(x.is_nan() && y.is_nan()) && ((x - y).abs() > tolerance || x.is_nan() != y.is_nan());
    match (a, b) {
        (None, None) => false,
        (Some(p), Some(q)) => {
            p.probs.len() != q.probs.len()
                || p.probs.iter().zip(q.probs.iter()).any(|(&x, &y)| differs(x, y))
                || differs(p.value, q.value)
        }
        _ => true,
    }
}

/// Re-executes every committed episode of `run` from its manifest, through the same code path
/// that recorded it, and checks every step.
///
/// A run recorded with an encoder re-encodes its observations with `encoder` (default: the
/// one the manifest names), which must have the recorded SHA-256; embeddings, and a policy's
/// probabilities and values, then match when every value is within `tolerance` (0: bit for bit).
/// An external agent's run replays the world from its recorded actions.
pub fn replay<T: Task>(
    run: &Run<T>,
    encoder: Option<&str>,
    tolerance: f32,
    on_episode: &(dyn Fn() + Sync),
) -> Result<VerifyReport, RecordError> {
    let mut manifest = run.manifest.clone();
    if let Some(expected) = &manifest.encoder_sha256 {
        let name =
            encoder.map(str::to_string).or_else(|| manifest.config.encoder().map(str::to_string)).unwrap_or_default();
        let found = crate::record::encoder_sha256(&name)?;
        if &found != expected {
            return Err(RecordError::Input(format!(
                "encoder '{name}' has SHA-256 {found}, but the run was recorded with {expected}; replay with the same encoder (--encoder FILE)"
            )));
        }
        manifest.config = manifest.config.with_encoder(name);
    }
    let external = manifest.config.external().cloned();
    let mut simulation = T::simulation(&manifest.config, &T::source(&manifest.config)?, None)?;
    let (mut steps_checked, mut hashes, mut divergence) = (0, Vec::new(), None);
    // Episodes are read a window at a time and replayed on the thread pool; what is found is
    // taken in episode order, so the report does not depend on the thread count.
    let window = episodes_per_thread(&manifest.config) * rayon::current_num_threads().max(1);
    let mut episodes = read_committed(&run.dir, &manifest);
    loop {
        let recorded: Vec<_> = episodes.by_ref().take(window).collect::<Result<_, _>>()?;
        if recorded.is_empty() {
            break;
        }
        if let Some(external) = &external {
            let played: Vec<(usize, &[T::Step])> =
                recorded.iter().map(|(steps, row)| (row.episode_index() as usize, steps.as_slice())).collect();
            T::set_agent(&mut simulation, T::external_agent(external_choices(external, &played)));
        }
        let simulation = &simulation;
        let checked = recorded
            .par_iter()
            .map(|(recorded, row)| {
                let k = row.episode_index() as usize;
                let (mut replayed, again) = T::play(simulation, k)?;
                let first = recorded.first().map_or(0, StepRecord::index);
                for (n, s) in replayed.iter_mut().enumerate() {
                    s.set_index(first + n as i64);
                }
                on_episode();
                let found = first_step_divergence::<T>(k as i64, recorded, &replayed, tolerance);
                Ok((recorded.len().min(replayed.len()), again.episode_hash().to_string(), found))
            })
            .collect::<Result<Vec<_>, RecordError>>()?;
        for (steps, hash, found) in checked {
            steps_checked += steps;
            hashes.push(hash);
            divergence = divergence.or(found);
        }
    }
    Ok(VerifyReport {
        episodes: manifest.completed_episodes,
        steps: steps_checked,
        divergence,
        recorded_content_hash: manifest.content_hash,
        replayed_content_hash: content_hash(&hashes),
        actions_from_record: external.is_some(),
    })
}

/// Episodes a replay window holds per thread: two, so that threads stay busy while a window's
/// longest episode finishes, or one for runs that store frames of 50,000 pixels or more
/// (224x224), where two held a third more memory (200 such episodes: 298 MB against 258 MB)
/// and were no faster.
fn episodes_per_thread<C: RunSettings>(config: &C) -> usize {
    let large = config.images() && config.observe().is_some_and(|[w, h]| w * h >= 50_000);
    if large { 1 } else { 2 }
}

/// The verdict on one episode of a diff.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeVerdict {
    /// Episode index.
    pub episode: i64,
    /// `same`, `different`, `only-left` or `only-right`.
    pub verdict: String,
    /// The first difference.
    pub divergence: Option<Divergence>,
    /// Right minus left, for every measure the episodes share.
    pub deltas: Option<Vec<(String, f64)>>,
}

/// The result of a diff.
#[derive(Clone, Debug, Serialize)]
pub struct DiffReport {
    /// Per-episode verdicts, in episode order.
    pub episodes: Vec<EpisodeVerdict>,
    /// Differences in the runs' configurations (and test sets).
    pub config_differences: Vec<String>,
    /// Whether everything matched.
    pub identical: bool,
}

/// The golden summary of a side.
fn golden<T: Task>(side: &Side<T>) -> Result<Golden<T::Config>, RecordError> {
    match side {
        Side::Run(run) => golden_of(run),
        Side::Golden(g) => Ok(g.clone()),
    }
}

/// Compares two runs, or a run and a golden file, of one task: configurations, then episode by
/// episode, and step by step when both are runs (read part by part, in lockstep).
pub fn diff<T: Task>(a: &Side<T>, b: &Side<T>) -> Result<DiffReport, RecordError> {
    let (ga, gb) = (golden(a)?, golden(b)?);
    let mut config_differences = Vec::new();
    let (ca, cb) =
        (serde_json::to_value(&ga.config).unwrap_or_default(), serde_json::to_value(&gb.config).unwrap_or_default());
    if let (Some(ma), Some(mb)) = (ca.as_object(), cb.as_object()) {
        for key in ma.keys().chain(mb.keys().filter(|k| !ma.contains_key(*k))) {
            let (va, vb) = (ma.get(key).cloned().unwrap_or_default(), mb.get(key).cloned().unwrap_or_default());
            if va != vb {
                config_differences.push(format!("{key}: {va} vs {vb}"));
            }
        }
    }
    if ga.testset_fingerprint != gb.testset_fingerprint {
        config_differences
            .push(format!("testset_fingerprint: {} vs {}", ga.testset_fingerprint, gb.testset_fingerprint));
    }
    let mut both = match (a, b) {
        (Side::Run(ra), Side::Run(rb)) => {
            Some(read_committed(&ra.dir, &ra.manifest).zip(read_committed(&rb.dir, &rb.manifest)))
        }
        _ => None,
    };
    let n = ga.episodes.len().max(gb.episodes.len());
    let mut episodes = Vec::with_capacity(n);
    for k in 0..n {
        let steps = match both.as_mut().and_then(Iterator::next) {
            Some((sa, sb)) => first_step_divergence::<T>(k as i64, &sa?.0, &sb?.0, 0.0),
            None => None,
        };
        let verdict =
            |v: &str, divergence, deltas| EpisodeVerdict { episode: k as i64, verdict: v.into(), divergence, deltas };
        episodes.push(match (ga.episodes.get(k), gb.episodes.get(k)) {
            (Some(ea), Some(eb)) if ea == eb && steps.is_none() => verdict("same", None, None),
            (Some(ea), Some(eb)) => {
                let divergence = steps.or_else(|| Some(episode_divergence(k, ea, eb)));
                verdict("different", divergence, Some(ea.measures.deltas(&eb.measures)))
            }
            (Some(_), None) => verdict("only-left", None, None),
            (None, _) => verdict("only-right", None, None),
        });
    }
    let identical = config_differences.is_empty() && episodes.iter().all(|e| e.verdict == "same");
    Ok(DiffReport { episodes, config_differences, identical })
}

/// The first episode-level field in which two golden episodes differ: the hash, else a measure.
fn episode_divergence(k: usize, a: &GoldenEpisode, b: &GoldenEpisode) -> Divergence {
    let differ = a.measures.0.iter().find(|(name, value)| b.measures.get(name) != Some(*value));
    let (field, expected, got) = match differ {
        Some((name, value)) if a.episode_hash == b.episode_hash => {
            (name.clone(), value.to_string(), b.measures.get(name).map_or("none".into(), |v| v.to_string()))
        }
        _ => ("episode_hash".into(), a.episode_hash.clone(), b.episode_hash.clone()),
    };
    Divergence { episode: k as i64, step: None, field, expected, got }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policy_outputs_are_compared_within_the_tolerance_and_nan_values_match() {
        let p = PolicyStep { probs: [0.2, 0.3, 0.5].into(), value: f32::NAN, epsilon: None, exploratory: false };
        let moved = PolicyStep { probs: [0.2, 0.3 + 1e-4, 0.5 - 1e-4].into(), ..p };
        let same = |a, b, tol| !policy_differs(a, b, tol);
        assert!(same(Some(p), Some(p), 0.0), "NaN values (no value given) are the same");
        assert!(!same(Some(p), Some(moved), 0.0));
        assert!(same(Some(p), Some(moved), 1e-3));
        assert!(!same(Some(p), None, 1.0));
        assert!(!same(Some(p), Some(PolicyStep { value: 0.5, ..p }), 1.0), "a value where NaN was recorded");
    }
}
