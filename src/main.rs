//! The `mcube` command: parse the arguments, run, map the result to an exit code.

use clap::Parser;
use std::process::ExitCode;

mod cli;

fn main() -> ExitCode {
    let args = cli::args::Args::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            cli::terminal::say(format_args!("{err:#}"));
            ExitCode::from(1)
        }
    }
}
