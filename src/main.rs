//! The `vsn` command line: parses arguments and dispatches to one module per subcommand.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) if cli::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            // One line: the error and its context chain, joined.
            eprintln!("vsn: error: {err:#}");
            ExitCode::from(2)
        }
    }
}
