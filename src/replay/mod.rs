//! Replay: re-execute a recorded run and verify every step; diff two runs (or a run and a
//! golden file) record by record without re-executing.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::Digest;

use crate::hash::hex;
use crate::record::{
    Manifest, RecordError, Simulation, StepRow, content_hash, encoder_sha256, external_choices, read_committed,
    read_committed_rows, step_rows,
};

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

/// Compares two step rows field by field, in a fixed order; returns the first difference.
/// Embeddings are compared bit for bit only when `embeddings` (a replay compares them within
/// its tolerance instead).
fn compare_steps(a: &StepRow, b: &StepRow, embeddings: bool) -> Option<(String, String, String)> {
    let f = |x: f64| format!("{x:?}");
    let opt_hash = |h: &Option<[u8; 32]>| h.map_or("none".to_string(), |h| hex(&h));
    let action = |a: Option<i64>| a.map_or("none".to_string(), |a| a.to_string());
    let image = |p: &Option<Vec<u8>>| {
        p.as_ref().map_or("none".to_string(), |p| format!("PNG with SHA-256 {}", hex(&sha2::Sha256::digest(p))))
    };
    let embedding = |e: &Option<Vec<f32>>| {
        e.as_ref().map_or("none".to_string(), |e| {
            let bytes: Vec<u8> = e.iter().flat_map(|v| v.to_le_bytes()).collect();
            format!("{} values with SHA-256 {}", e.len(), hex(&sha2::Sha256::digest(&bytes)))
        })
    };
    let fields: [(&str, String, String); 14] = [
        ("action", action(a.action), action(b.action)),
        ("pose.x", f(a.pose[0]), f(b.pose[0])),
        ("pose.z", f(a.pose[1]), f(b.pose[1])),
        ("pose.dir", f(a.pose[2]), f(b.pose[2])),
        ("next.reward", f(a.reward), f(b.reward)),
        ("next.done", a.done.to_string(), b.done.to_string()),
        ("next.success", a.success.to_string(), b.success.to_string()),
        ("next.reached", a.reached.to_string(), b.reached.to_string()),
        ("distance.euclidean", f(a.distance), f(b.distance)),
        ("observation.hash", opt_hash(&a.observation_hash), opt_hash(&b.observation_hash)),
        ("state_hash", hex(&a.state_hash), hex(&b.state_hash)),
        ("frame_index", a.frame_index.to_string(), b.frame_index.to_string()),
        ("observation.image", image(&a.image_png), image(&b.image_png)),
        ("observation.embedding", embedding(&a.embedding), embedding(&b.embedding)),
    ];
    fields
        .into_iter()
        .filter(|(n, _, _)| embeddings || *n != "observation.embedding")
        .find(|(_, x, y)| x != y)
        .map(|(n, x, y)| (n.to_string(), x, y))
}

fn first_step_divergence(episode: i64, a: &[StepRow], b: &[StepRow], embeddings: bool) -> Option<Divergence> {
    for (sa, sb) in a.iter().zip(b) {
        if let Some((field, expected, got)) = compare_steps(sa, sb, embeddings) {
            return Some(Divergence { episode, step: Some(sa.frame_index), field, expected, got });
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

/// The first step whose embedding differs by more than `tolerance` in some value.
fn first_embedding_divergence(episode: i64, a: &[StepRow], b: &[StepRow], tolerance: f32) -> Option<Divergence> {
    a.iter().zip(b).find_map(|(sa, sb)| {
        let (ea, eb) = (sa.embedding.as_deref().unwrap_or(&[]), sb.embedding.as_deref().unwrap_or(&[]));
        let worst = if ea.len() == eb.len() {
            ea.iter().zip(eb).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
        } else {
            f32::INFINITY
        };
        (worst > tolerance || worst.is_nan()).then(|| Divergence {
            episode,
            step: Some(sa.frame_index),
            field: "observation.embedding".to_string(),
            expected: format!("{} values", ea.len()),
            got: format!("{} values, largest difference {worst:e}", eb.len()),
        })
    })
}

/// The first step whose policy outputs (probabilities, value) differ by more than `tolerance`
/// (0: bit for bit; two NaN values, a policy that gave no value, are the same).
fn first_policy_divergence(episode: i64, a: &[StepRow], b: &[StepRow], tolerance: f32) -> Option<Divergence> {
    let differs =
        |x: f32, y: f32| !(x.is_nan() && y.is_nan()) && ((x - y).abs() > tolerance || x.is_nan() != y.is_nan());
    a.iter().zip(b).find_map(|(sa, sb)| {
        let describe = |p: Option<crate::record::PolicyStep>| {
            p.map_or("none".to_string(), |p| format!("probs {:?} value {:?}", p.probs, p.value))
        };
        let diverged = match (sa.policy, sb.policy) {
            (None, None) => false,
            (Some(p), Some(q)) => {
                p.probs.len() != q.probs.len()
                    || p.probs.iter().zip(q.probs.iter()).any(|(&x, &y)| differs(x, y))
                    || differs(p.value, q.value)
            }
            _ => true,
        };
        diverged.then(|| Divergence {
            episode,
            step: Some(sa.frame_index),
            field: "policy".to_string(),
            expected: describe(sa.policy),
            got: describe(sb.policy),
        })
    })
}

/// Re-executes every completed episode of the run in `dir` from its manifest, through the
/// same code path that recorded it, and checks every step.
///
/// A run recorded with an encoder re-encodes its observations with `encoder` (default: the
/// one the manifest names), which must have the recorded SHA-256; embeddings, and a policy's
/// probabilities and values, then match when every value is within `tolerance` (0: bit for bit).
pub fn verify(
    dir: &Path,
    encoder: Option<&str>,
    tolerance: f32,
    on_episode: &(dyn Fn() + Sync),
) -> Result<VerifyReport, RecordError> {
    let mut manifest = Manifest::load(&dir.join("manifest.json"))?;
    if let Some(expected) = &manifest.encoder_sha256 {
        let name = encoder.map(str::to_string).or_else(|| manifest.config.encoder.clone()).unwrap_or_default();
        let found = encoder_sha256(&name)?;
        if &found != expected {
            return Err(RecordError::Input(format!(
                "encoder '{name}' has SHA-256 {found}, but the run was recorded with {expected}; replay with the same encoder (--encoder FILE)"
            )));
        }
        manifest.config.encoder = Some(name);
    }
    let mut steps_checked = 0;
    let mut hashes = Vec::new();
    let mut divergence = None;
    let simulation = Simulation::new(&manifest.config)?;
    for episode in read_committed(dir, &manifest) {
        let (recorded, row) = episode?;
        let k = row.episode_index as usize;
        let replayed = match &manifest.config.external {
            Some(external) => {
                let choices = external_choices(external, &[(k, &recorded)]);
                Simulation::external(&manifest.config, choices)?.episode(k)?
            }
            None => simulation.episode(k)?,
        };
        let first = recorded.first().map_or(0, |s| s.index);
        let replayed_rows = step_rows(&replayed, first);
        steps_checked += recorded.len().min(replayed_rows.len());
        hashes.push(hex(&replayed.hash()));
        on_episode();
        if divergence.is_none() {
            divergence = first_step_divergence(k as i64, &recorded, &replayed_rows, false)
                .or_else(|| first_policy_divergence(k as i64, &recorded, &replayed_rows, tolerance))
                .or_else(|| first_embedding_divergence(k as i64, &recorded, &replayed_rows, tolerance));
        }
    }
    Ok(VerifyReport {
        episodes: manifest.completed_episodes,
        steps: steps_checked,
        divergence,
        recorded_content_hash: manifest.content_hash,
        replayed_content_hash: content_hash(&hashes),
        actions_from_record: manifest.config.external.is_some(),
    })
}

/// A golden file: a run's identity and per-episode hashes and metrics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Golden {
    /// Schema (`vsn.golden/1`).
    pub schema: String,
    /// The run's configuration, as in its manifest.
    pub config: crate::record::RunConfig,
    /// Test-set fingerprint.
    pub testset_fingerprint: String,
    /// Content hash.
    pub content_hash: Option<String>,
    /// Episodes.
    pub episodes: Vec<GoldenEpisode>,
}

/// One golden episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoldenEpisode {
    /// Episode index.
    pub episode_index: i64,
    /// Steps.
    pub length: i64,
    /// Return.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// Reference success flag.
    pub success: bool,
    /// SPL.
    pub spl: f64,
    /// DTG.
    pub dtg: f64,
    /// Episode hash.
    pub episode_hash: String,
}

/// Schema of golden files.
pub const GOLDEN_SCHEMA: &str = "vsn.golden/1";

/// The golden summary of a run directory.
pub fn golden_of(dir: &Path) -> Result<Golden, RecordError> {
    let manifest = Manifest::load(&dir.join("manifest.json"))?;
    let episodes = read_committed_rows(dir, &manifest)?
        .into_iter()
        .map(|r| GoldenEpisode {
            episode_index: r.episode_index,
            length: r.length,
            episode_return: r.episode_return,
            success: r.success,
            spl: r.spl,
            dtg: r.dtg,
            episode_hash: r.episode_hash,
        })
        .collect();
    Ok(Golden {
        schema: GOLDEN_SCHEMA.to_string(),
        config: manifest.config,
        testset_fingerprint: manifest.testset_fingerprint,
        content_hash: manifest.content_hash,
        episodes,
    })
}

/// Loads a golden file.
pub fn load_golden(path: &Path) -> Result<Golden, RecordError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| RecordError::Io { path: path.display().to_string(), message: e.to_string() })?;
    let golden: Golden = serde_json::from_str(&text).map_err(|e| RecordError::Corrupt {
        path: path.display().to_string(),
        message: format!("not a vsn golden file ({e})"),
    })?;
    if golden.schema != GOLDEN_SCHEMA {
        return Err(RecordError::Version {
            path: path.display().to_string(),
            found: golden.schema,
            expected: GOLDEN_SCHEMA.to_string(),
        });
    }
    Ok(golden)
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
    /// Right minus left: return, length, success, SPL, DTG.
    pub deltas: Option<[f64; 5]>,
}

/// The result of a diff.
#[derive(Clone, Debug, Serialize)]
pub struct DiffReport {
    /// Per-episode verdicts, in episode order.
    pub episodes: Vec<EpisodeVerdict>,
    /// Differences in the runs' configurations.
    pub config_differences: Vec<String>,
    /// Whether everything matched.
    pub identical: bool,
}

/// A side of a diff: a run directory (with steps) or a golden file (episode level only).
enum Side {
    Run(std::path::PathBuf, Golden),
    Golden(Golden),
}

impl Side {
    fn open(path: &Path) -> Result<Side, RecordError> {
        if path.is_dir() {
            Ok(Side::Run(path.to_path_buf(), golden_of(path)?))
        } else {
            Ok(Side::Golden(load_golden(path)?))
        }
    }

    fn golden(&self) -> &Golden {
        match self {
            Side::Run(_, g) | Side::Golden(g) => g,
        }
    }
}

/// Compares two runs, or a run and a golden file, record by record.
pub fn diff(left: &Path, right: &Path) -> Result<DiffReport, RecordError> {
    let (a, b) = (Side::open(left)?, Side::open(right)?);
    let (ga, gb) = (a.golden(), b.golden());
    let mut config_differences = Vec::new();
    let (ca, cb) =
        (serde_json::to_value(&ga.config).unwrap_or_default(), serde_json::to_value(&gb.config).unwrap_or_default());
    if let (Some(ma), Some(mb)) = (ca.as_object(), cb.as_object()) {
        for (key, va) in ma {
            let vb = mb.get(key).cloned().unwrap_or_default();
            if *va != vb {
                config_differences.push(format!("{key}: {va} vs {vb}"));
            }
        }
    }
    let n = ga.episodes.len().max(gb.episodes.len());
    let mut episodes = Vec::with_capacity(n);
    // Two runs are compared step by step too, reading both part by part in lockstep.
    let mut both = match (&a, &b) {
        (Side::Run(da, _), Side::Run(db, _)) => {
            let (ma, mb) = (Manifest::load(&da.join("manifest.json"))?, Manifest::load(&db.join("manifest.json"))?);
            Some(read_committed(da, &ma).zip(read_committed(db, &mb)))
        }
        _ => None,
    };
    for k in 0..n {
        let steps_divergence = match both.as_mut().and_then(Iterator::next) {
            Some((sa, sb)) => first_step_divergence(k as i64, &sa?.0, &sb?.0, true),
            None => None,
        };
        let verdict = match (ga.episodes.get(k), gb.episodes.get(k)) {
            (Some(ea), Some(eb)) if ea == eb && steps_divergence.is_none() => {
                EpisodeVerdict { episode: k as i64, verdict: "same".into(), divergence: None, deltas: None }
            }
            (Some(ea), Some(eb)) => {
                let deltas = [
                    eb.episode_return - ea.episode_return,
                    (eb.length - ea.length) as f64,
                    f64::from(u8::from(eb.success)) - f64::from(u8::from(ea.success)),
                    eb.spl - ea.spl,
                    eb.dtg - ea.dtg,
                ];
                let divergence = steps_divergence.or_else(|| {
                    Some(Divergence {
                        episode: k as i64,
                        step: None,
                        field: "episode_hash".into(),
                        expected: ea.episode_hash.clone(),
                        got: eb.episode_hash.clone(),
                    })
                });
                EpisodeVerdict { episode: k as i64, verdict: "different".into(), divergence, deltas: Some(deltas) }
            }
            (Some(_), None) => {
                EpisodeVerdict { episode: k as i64, verdict: "only-left".into(), divergence: None, deltas: None }
            }
            (None, _) => {
                EpisodeVerdict { episode: k as i64, verdict: "only-right".into(), divergence: None, deltas: None }
            }
        };
        episodes.push(verdict);
    }
    let identical = config_differences.is_empty() && episodes.iter().all(|e| e.verdict == "same");
    Ok(DiffReport { episodes, config_differences, identical })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::PolicyStep;

    fn row(policy: Option<PolicyStep>) -> StepRow {
        StepRow {
            episode_index: 0,
            frame_index: 1,
            index: 1,
            timestamp: 0.1,
            action: Some(2),
            reward: 0.0,
            done: false,
            success: false,
            reached: false,
            pose: [1.5, 1.5, 0.0],
            distance: 1.0,
            state_hash: [0; 32],
            observation_hash: None,
            image_png: None,
            embedding: None,
            policy,
        }
    }

    #[test]
    fn policy_outputs_are_compared_within_the_tolerance_and_nan_values_match() {
        let p = PolicyStep { probs: [0.2, 0.3, 0.5].into(), value: f32::NAN, epsilon: None, exploratory: false };
        let moved = PolicyStep { probs: [0.2, 0.3 + 1e-4, 0.5 - 1e-4].into(), ..p };
        let same = |a, b, tol| first_policy_divergence(0, &[row(a)], &[row(b)], tol).is_none();
        assert!(same(Some(p), Some(p), 0.0), "NaN values (no value given) are the same");
        assert!(!same(Some(p), Some(moved), 0.0));
        assert!(same(Some(p), Some(moved), 1e-3));
        assert!(!same(Some(p), None, 1.0));
        assert!(!same(Some(p), Some(PolicyStep { value: 0.5, ..p }), 1.0), "a value where NaN was recorded");
        let d = first_policy_divergence(0, &[row(Some(p))], &[row(Some(moved))], 0.0).unwrap();
        assert_eq!((d.field.as_str(), d.step), ("policy", Some(1)));
    }
}
