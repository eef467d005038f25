//! `mcube generate man|completions`: the man page and completion scripts, built from the
//! same clap definitions as `--help`.

use super::args::{Args, GenerateWhat};
use clap::CommandFactory;
use std::io::Write;

/// Writes the requested document to `out`.
pub fn generate(what: GenerateWhat, shell: clap_complete::Shell, out: &mut dyn Write) -> std::io::Result<()> {
    let mut command = Args::command();
    match what {
        GenerateWhat::Man => clap_mangen::Man::new(command).render(out),
        GenerateWhat::Completions => {
            clap_complete::generate(shell, &mut command, "mcube", out);
            Ok(())
        }
    }
}
