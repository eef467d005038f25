//! The `mcube` command: parse the arguments, run, map the result to an exit code.

use std::process::ExitCode;

mod cli;

fn main() -> ExitCode {
    cli::run(cli::args::parse())
}
