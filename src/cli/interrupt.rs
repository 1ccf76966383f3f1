//! Ctrl-C (SIGINT) in any command: one handler for the process ([`install`], first thing in
//! `main`), told by each command what it keeps ([`on_interrupt`]). It clears the progress bar,
//! says in one line what was kept and how to go on (or that nothing was written), removes any
//! partial output, and exits 130 as an interrupted command does.
//!
//! What was committed stays: a run is committed part by part, the manifest last, and the
//! handler holds off any further manifest write while it reads the manifest, so the count it
//! says is exactly what stays committed; a training run keeps its checkpoints; an export or a
//! report is written under a temporary name ([`vsn::output`]) that the handler removes.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use indicatif::ProgressBar;

/// What an interrupted command keeps.
#[derive(Clone, Debug)]
pub enum Kept {
    /// Nothing: the command only reads (eval, verify, replay, table, bench).
    Nothing,
    /// The run being recorded in `dir`, of `episodes` episodes: every committed one.
    Episodes { dir: PathBuf, episodes: usize },
    /// The training run in `dir`, of `updates` updates: every checkpointed one.
    #[cfg(feature = "train")]
    Updates { dir: PathBuf, updates: usize },
    /// An output written whole or not at all: nothing, once its partial file is removed.
    Output(PathBuf),
}

struct State {
    kept: Kept,
    bar: Option<ProgressBar>,
}

static STATE: Mutex<Option<State>> = Mutex::new(None);

/// Installs the process's one handler; until a command says otherwise, an interrupted command
/// says it stopped and that it wrote nothing.
pub fn install() {
    // A failure (a handler already set by an embedding process) leaves the default signal.
    let _ = ctrlc::set_handler(|| {
        let _no_more_commits = vsn::record::hold_manifest_writes();
        let state = STATE.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take();
        let kept = match state {
            Some(State { kept, bar }) => {
                if let Some(bar) = bar {
                    bar.finish_and_clear();
                }
                kept
            }
            None => Kept::Nothing,
        };
        eprintln!("{}", said(&kept));
        std::process::exit(130);
    });
}

/// Tells the handler what the command now running keeps, and the progress bar to clear.
pub fn on_interrupt(kept: Kept, bar: Option<&ProgressBar>) {
    *STATE.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(State { kept, bar: bar.cloned() });
}

/// The line an interrupted command prints, after removing what must not stay.
fn said(kept: &Kept) -> String {
    match kept {
        Kept::Nothing => "interrupted: nothing was written".to_string(),
        Kept::Episodes { dir, episodes } => format!(
            "interrupted: {} of {episodes} episodes committed to {}; continue with vsn record --resume {}",
            super::progress::committed_episodes(dir),
            dir.display(),
            dir.display()
        ),
        #[cfg(feature = "train")]
        Kept::Updates { dir, updates } => match checkpointed_updates(dir) {
            Some(0) | None => format!(
                "interrupted: no update of {} is checkpointed yet; continue with vsn train --resume {} (it starts from update 0)",
                dir.display(),
                dir.display()
            ),
            Some(done) => format!(
                "interrupted: {done} of {updates} updates checkpointed in {}; continue with vsn train --resume {}",
                dir.display(),
                dir.display()
            ),
        },
        Kept::Output(out) => {
            vsn::output::remove_partial(out);
            format!("interrupted: nothing was written to {}", out.display())
        }
    }
}

/// The updates of the training run in `dir`'s latest checkpoint (none when it has none).
#[cfg(feature = "train")]
fn checkpointed_updates(dir: &Path) -> Option<usize> {
    vsn::train::checkpoints(dir).ok()?.last().copied()
}
