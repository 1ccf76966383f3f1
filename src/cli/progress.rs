//! Progress bars on a terminal; silence in CI, in pipes and with `--json`.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How many episodes the recorded run in `dir` has committed (0 where it has no readable
/// manifest yet, or is a training run).
pub fn committed_episodes(dir: &std::path::Path) -> usize {
    match vsn::record::open_run(dir) {
        Ok(run) => vsn::on_run!(run, r => r.manifest.completed_episodes, _d => 0),
        Err(_) => 0,
    }
}

/// A bar over the committed episodes of the recorded runs `runs`, each counted as it is
/// verified and again as it is read (hidden where none is a readable recorded run: the command
/// then names what it is).
pub fn verified_then_read(runs: &[&std::path::Path], label: &str) -> ProgressBar {
    let episodes: u64 = runs.iter().map(|run| committed_episodes(run) as u64).sum();
    bar(2 * episodes, label, episodes == 0)
}

/// A progress bar over `len` items, hidden unless stderr is a terminal outside CI.
pub fn bar(len: u64, label: &str, quiet: bool) -> ProgressBar {
    let visible = !quiet && std::io::stderr().is_terminal() && std::env::var_os("CI").is_none();
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if visible { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() },
    );
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed} (ETA {eta})") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(label.to_string());
    if visible {
        // Redrawn every second, so the clock moves while one long item (a training update) runs.
        bar.enable_steady_tick(std::time::Duration::from_secs(1));
    }
    bar
}
