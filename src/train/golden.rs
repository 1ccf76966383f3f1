//! Golden copies of training runs (`goldens/NAME`): one checkpoint of a run with its
//! `train.json` and updates table, without the step records or the other checkpoints, so that
//! tests re-evaluate a trained policy from a few megabytes. The copy says what it is in its
//! checkpoint's own sealed state ([`GoldenCopy`]): `vsn verify` then checks every file it keeps
//! and does not ask for what it left behind.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{CheckpointState, TrainError, checkpoint_name, checkpoint_state, latest_checkpoint, read_manifest};
use super::{read_updates, updates_sha256};
use crate::record::{FileSum, RecordError};

/// What a golden copy keeps of its run, recorded in its checkpoint's state.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GoldenCopy {
    /// The seal (`state_sha256`) of the run's own checkpoint, whose list of step records the
    /// copy leaves behind (none for runs made before checkpoints were sealed).
    pub run_state_sha256: Option<String>,
    /// Whether the copy keeps the run's updates table (`updates.parquet`).
    pub updates_table: bool,
    /// Whether its weights file keeps Adam's moments (the run's file as it is); without them it
    /// holds the parameters alone, a third of the size, which is all an evaluation reads.
    #[serde(default = "yes", skip_serializing_if = "is_yes")]
    pub moments: bool,
}

fn yes() -> bool {
    true
}

fn is_yes(b: &bool) -> bool {
    *b
}

/// Writes the golden copy of the training run `run` at its checkpoint after `update` updates
/// (its latest when none) into the new folder `out`, with the parameters alone when
/// `parameters_only` (Adam's moments left behind); `run` may itself be a copy, which is then
/// sealed again. Refuses a checkpoint whose weights, `train.json` or update rows differ from
/// what it recorded. Returns the copy's checkpoint state.
pub fn write_golden_copy(
    run: &Path,
    update: Option<usize>,
    out: &Path,
    parameters_only: bool,
) -> Result<CheckpointState, TrainError> {
    read_manifest(run)?;
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new folder)").into());
    }
    let state = match update {
        Some(u) => checkpoint_state(run, u)?,
        None => latest_checkpoint(run)?
            .ok_or_else(|| TrainError::Config(format!("{} has no checkpoint to copy", run.display())))?,
    };
    let u = state.updates_done;
    let weights = run.join(checkpoint_name(u, "safetensors"));
    let damaged =
        |what: &Path| RecordError::damaged(run, format!("{}: differs from checkpoint {u}'s record", what.display()));
    if FileSum::of(&weights, None)?.as_ref() != Some(&state.weights) {
        return Err(damaged(&weights).into());
    }
    let train_json = run.join("train.json");
    if let Some(sum) = &state.train_json
        && FileSum::of(&train_json, None)?.as_ref() != Some(sum)
    {
        return Err(damaged(&train_json).into());
    }
    let updates = run.join("updates.parquet");
    let rows = if updates.exists() { Some(read_updates(&updates)?) } else { None };
    if let (Some(rows), Some(hash)) = (&rows, &state.updates_sha256)
        && (rows.len() < u || updates_sha256(&rows[..u]) != *hash)
    {
        return Err(damaged(&updates).into());
    }
    let moments = state.golden.as_ref().is_none_or(|g| g.moments) && !parameters_only;
    let golden = GoldenCopy {
        run_state_sha256: state.golden.as_ref().map_or(state.state_sha256.clone(), |g| g.run_state_sha256.clone()),
        updates_table: rows.is_some(),
        moments,
    };
    let write = |dir: &Path| -> Result<CheckpointState, TrainError> {
        let io = |p: &Path, e: std::io::Error| TrainError::from(RecordError::io(p, e));
        std::fs::create_dir_all(dir.join("checkpoints")).map_err(|e| io(dir, e))?;
        std::fs::copy(&train_json, dir.join("train.json")).map_err(|e| io(&train_json, e))?;
        let copied = dir.join(checkpoint_name(u, "safetensors"));
        if moments {
            std::fs::copy(&weights, &copied).map_err(|e| io(&weights, e))?;
        } else {
            // The parameters alone: the weights file without Adam's tensors, written as a
            // checkpoint is (safetensors orders tensors by name, so the bytes are stable).
            let tensors: std::collections::HashMap<String, candle_core::Tensor> =
                candle_core::safetensors::load(&weights, &candle_core::Device::Cpu)?
                    .into_iter()
                    .filter(|(name, _)| !name.starts_with("adam."))
                    .collect();
            candle_core::safetensors::save(&tensors, &copied)?;
        }
        match &rows {
            // The table as the checkpoint left it: the run's own when no update followed, else
            // its first `u` rows written again.
            Some(rows) if rows.len() == u => {
                std::fs::copy(&updates, dir.join("updates.parquet")).map_err(|e| io(&updates, e))?;
            }
            Some(rows) => super::write_updates(&dir.join("updates.parquet"), &rows[..u])?,
            None => {}
        }
        let weights = FileSum::of(&copied, None)?.ok_or_else(|| RecordError::io(&copied, "vanished after writing"))?;
        let mut copy = CheckpointState {
            files: Default::default(),
            weights,
            golden: Some(golden.clone()),
            state_sha256: None,
            ..state.clone()
        };
        copy.state_sha256 = Some(copy.own_sha256().map_err(|e| RecordError::io(&copied, e))?);
        super::write_json(&dir.join(checkpoint_name(u, "json")), &copy)?;
        Ok(copy)
    };
    crate::output::write_whole(out, write, |p, e| RecordError::io(p, e).into())
}
