//! `mcube generate man|completions`: the man page and completion scripts, built from the
//! same clap definitions as `--help`.

use super::args::{Args, GenerateWhat};
use clap::CommandFactory;
use std::io::Write;

/// The man page: clap_mangen's sections, with the subcommands described in place (with
/// their options) instead of a list of pages that are not installed.
fn man(command: clap::Command, out: &mut dyn Write) -> std::io::Result<()> {
    let page = clap_mangen::Man::new(command.clone());
    page.render_title(out)?;
    page.render_name_section(out)?;
    page.render_synopsis_section(out)?;
    page.render_description_section(out)?;
    page.render_options_section(out)?;
    writeln!(out, ".SH COMMANDS")?;
    for sub in command.get_subcommands().filter(|s| s.get_name() != "help") {
        let positionals: Vec<String> = sub
            .get_positionals()
            .map(|a| a.get_value_names().map_or_else(|| a.get_id().to_string(), |v| v.join(" ")))
            .collect();
        writeln!(out, ".TP\n\\fBmcube {}\\fR {}", sub.get_name(), roff(&positionals.join(" ")))?;
        writeln!(out, "{}", roff(&sub.get_about().map(|a| a.to_string()).unwrap_or_default()))?;
        for arg in sub.get_arguments().filter(|a| !a.is_positional() && a.get_id() != "help") {
            let name = arg.get_long().map_or_else(|| arg.get_id().to_string(), |l| format!("--{l}"));
            item(out, &name, arg.get_help())?;
        }
        for arg in sub.get_positionals() {
            let possible: Vec<String> =
                arg.get_possible_values().iter().map(|v| v.get_name().to_string()).collect();
            if !possible.is_empty() {
                item(out, &possible.join("|"), arg.get_help())?;
            }
        }
    }
    page.render_extra_section(out)?;
    page.render_version_section(out)
}

/// One indented, tagged paragraph: `term` in bold, then its help.
fn item(out: &mut dyn Write, term: &str, help: Option<&clap::builder::StyledStr>) -> std::io::Result<()> {
    let help = help.map(|h| h.to_string()).unwrap_or_default();
    writeln!(out, ".RS\n.TP\n\\fB{}\\fR\n{}\n.RE", roff(term), roff(&help))
}

/// Text escaped for roff: backslashes, hyphens (so that flags stay literal), and a dot or
/// quote at the start of a line.
fn roff(text: &str) -> String {
    let escaped = text.replace('\\', "\\e").replace('-', "\\-");
    match escaped.chars().next() {
        Some('.') | Some('\'') => format!("\\&{escaped}"),
        _ => escaped,
    }
}

/// Writes the requested document to `out`.
pub fn generate(what: GenerateWhat, shell: clap_complete::Shell, out: &mut dyn Write) -> std::io::Result<()> {
    let mut command = Args::command();
    match what {
        GenerateWhat::Man => man(command, out),
        GenerateWhat::Completions => {
            clap_complete::generate(shell, &mut command, "mcube", out);
            Ok(())
        }
    }
}
