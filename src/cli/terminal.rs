//! What reaches the terminal: every line mcube prints to stderr goes through `say`, which
//! escapes control characters (an ESC, BEL or NUL from a file's header, a label name or a
//! path would otherwise act on the terminal) and keeps each message on one line.

/// `text` with every control character written as an escape: `\n`, `\t`, `\r` and
/// `\u{1b}` style for the rest. Printable text, including non-ASCII, is unchanged.
pub fn escape_controls(text: &str) -> String {
    if !text.chars().any(char::is_control) {
        return text.to_string();
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => out.push_str(&format!("\\u{{{:x}}}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

/// Prints `mcube: <message>` on stderr, escaped.
pub fn say(message: impl std::fmt::Display) {
    eprintln!("mcube: {}", escape_controls(&message.to_string()));
}

#[cfg(test)]
mod tests {
    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(super::escape_controls("plain ü"), "plain ü");
        assert_eq!(super::escape_controls("a\u{1b}[31mb\u{7}\0\nc"), "a\\u{1b}[31mb\\u{7}\\u{0}\\nc");
    }
}
