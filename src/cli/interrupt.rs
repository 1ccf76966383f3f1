//! Ctrl-C (SIGINT) during a command that records: say how many episodes of the run are
//! committed and how to continue it, then exit 130 as an interrupted command does. What was
//! committed stays: a run is committed part by part, the manifest last, and the handler holds
//! off any further manifest write while it reads the manifest, so the count it says is exactly
//! what stays committed.

use std::path::Path;

use indicatif::ProgressBar;

/// Installs the handler for the run being recorded in `dir` (`episodes` of them), clearing
/// `bar` before it speaks.
pub fn say_what_is_committed(dir: &Path, episodes: usize, bar: &ProgressBar) {
    let (dir, bar) = (dir.to_path_buf(), bar.clone());
    // Only one handler per process; a second call (none in vsn) would leave the first in place.
    let _ = ctrlc::set_handler(move || {
        let _no_more_commits = vsn::record::hold_manifest_writes();
        bar.finish_and_clear();
        let committed = committed(&dir);
        eprintln!(
            "interrupted: {committed} of {episodes} episodes committed to {}; continue with vsn record --resume {}",
            dir.display(),
            dir.display()
        );
        std::process::exit(130);
    });
}

/// How many episodes the run in `dir` has committed (0 when it has no readable manifest yet).
fn committed(dir: &Path) -> usize {
    match vsn::record::open_run(dir) {
        Ok(run) => vsn::on_run!(run, r => r.manifest.completed_episodes, _d => 0),
        Err(_) => 0,
    }
}
