//! A 5 x 7 pixel font for the printable ASCII characters, drawn at a whole-number scale.
//!
//! Each glyph is mcube's own: seven rows of five cells, `#` for ink, written out below so a
//! reader can see (and fix) a letter. A character outside printable ASCII is drawn as `?`;
//! callers pass text from files through as is, and this is where it becomes harmless.
//! There is no kerning, no anti-aliasing and no other size: a caption, not typography.

use super::Image;

/// Cell width of a glyph, in font pixels (five of ink and one of space).
pub const ADVANCE: usize = 6;
/// Glyph height in font pixels.
pub const HEIGHT: usize = 7;

/// Glyphs of the characters from ' ' (32) to '~' (126), in order: seven rows of five cells
/// separated by spaces.
const GLYPHS: [&str; 95] = [
    "..... ..... ..... ..... ..... ..... .....", // ' '
    "..#.. ..#.. ..#.. ..#.. ..#.. ..... ..#..", // !
    ".#.#. .#.#. ..... ..... ..... ..... .....", // "
    ".#.#. .#.#. ##### .#.#. ##### .#.#. .#.#.", // #
    "..#.. .#### #.#.. .###. ..#.# ####. ..#..", // $
    "##... ##..# ...#. ..#.. .#... #..## ...##", // %
    ".##.. #..#. #.#.. .#... #.#.# #..#. .##.#", // &
    "..#.. ..#.. ..... ..... ..... ..... .....", // '
    "...#. ..#.. .#... .#... .#... ..#.. ...#.", // (
    ".#... ..#.. ...#. ...#. ...#. ..#.. .#...", // )
    "..... ..#.. #.#.# .###. #.#.# ..#.. .....", // *
    "..... ..#.. ..#.. ##### ..#.. ..#.. .....", // +
    "..... ..... ..... ..... .##.. ..#.. .#...", // ,
    "..... ..... ..... ##### ..... ..... .....", // -
    "..... ..... ..... ..... ..... .##.. .##..", // .
    "..... ....# ...#. ..#.. .#... #.... .....", // /
    ".###. #...# #..## #.#.# ##..# #...# .###.", // 0
    "..#.. .##.. ..#.. ..#.. ..#.. ..#.. .###.", // 1
    ".###. #...# ....# ...#. ..#.. .#... #####", // 2
    "##### ...#. ..#.. ...#. ....# #...# .###.", // 3
    "...#. ..##. .#.#. #..#. ##### ...#. ...#.", // 4
    "##### #.... ####. ....# ....# #...# .###.", // 5
    "..##. .#... #.... ####. #...# #...# .###.", // 6
    "##### ....# ...#. ..#.. .#... .#... .#...", // 7
    ".###. #...# #...# .###. #...# #...# .###.", // 8
    ".###. #...# #...# .#### ....# ...#. .##..", // 9
    "..... .##.. .##.. ..... .##.. .##.. .....", // :
    "..... .##.. .##.. ..... .##.. ..#.. .#...", // ;
    "...#. ..#.. .#... #.... .#... ..#.. ...#.", // <
    "..... ..... ##### ..... ##### ..... .....", // =
    ".#... ..#.. ...#. ....# ...#. ..#.. .#...", // >
    ".###. #...# ....# ...#. ..#.. ..... ..#..", // ?
    ".###. #...# ....# .##.# #.#.# #.#.# .###.", // @
    ".###. #...# #...# ##### #...# #...# #...#", // A
    "####. #...# #...# ####. #...# #...# ####.", // B
    ".###. #...# #.... #.... #.... #...# .###.", // C
    "###.. #..#. #...# #...# #...# #..#. ###..", // D
    "##### #.... #.... ####. #.... #.... #####", // E
    "##### #.... #.... ####. #.... #.... #....", // F
    ".###. #...# #.... #.### #...# #...# .####", // G
    "#...# #...# #...# ##### #...# #...# #...#", // H
    ".###. ..#.. ..#.. ..#.. ..#.. ..#.. .###.", // I
    "..### ...#. ...#. ...#. ...#. #..#. .##..", // J
    "#...# #..#. #.#.. ##... #.#.. #..#. #...#", // K
    "#.... #.... #.... #.... #.... #.... #####", // L
    "#...# ##.## #.#.# #.#.# #...# #...# #...#", // M
    "#...# #...# ##..# #.#.# #..## #...# #...#", // N
    ".###. #...# #...# #...# #...# #...# .###.", // O
    "####. #...# #...# ####. #.... #.... #....", // P
    ".###. #...# #...# #...# #.#.# #..#. .##.#", // Q
    "####. #...# #...# ####. #.#.. #..#. #...#", // R
    ".#### #.... #.... .###. ....# ....# ####.", // S
    "##### ..#.. ..#.. ..#.. ..#.. ..#.. ..#..", // T
    "#...# #...# #...# #...# #...# #...# .###.", // U
    "#...# #...# #...# #...# #...# .#.#. ..#..", // V
    "#...# #...# #...# #.#.# #.#.# #.#.# .#.#.", // W
    "#...# #...# .#.#. ..#.. .#.#. #...# #...#", // X
    "#...# #...# .#.#. ..#.. ..#.. ..#.. ..#..", // Y
    "##### ....# ...#. ..#.. .#... #.... #####", // Z
    ".###. .#... .#... .#... .#... .#... .###.", // [
    "..... #.... .#... ..#.. ...#. ....# .....", // \
    ".###. ...#. ...#. ...#. ...#. ...#. .###.", // ]
    "..#.. .#.#. #...# ..... ..... ..... .....", // ^
    "..... ..... ..... ..... ..... ..... #####", // _
    ".#... ..#.. ..... ..... ..... ..... .....", // `
    "..... ..... .###. ....# .#### #...# .####", // a
    "#.... #.... #.##. ##..# #...# #...# ####.", // b
    "..... ..... .###. #.... #.... #...# .###.", // c
    "....# ....# .##.# #..## #...# #...# .####", // d
    "..... ..... .###. #...# ##### #.... .###.", // e
    "..##. .#..# .#... ###.. .#... .#... .#...", // f
    "..... .#### #...# #...# .#### ....# .###.", // g
    "#.... #.... #.##. ##..# #...# #...# #...#", // h
    "..#.. ..... .##.. ..#.. ..#.. ..#.. .###.", // i
    "...#. ..... ..##. ...#. ...#. #..#. .##..", // j
    "#.... #.... #..#. #.#.. ##... #.#.. #..#.", // k
    ".##.. ..#.. ..#.. ..#.. ..#.. ..#.. .###.", // l
    "..... ..... ##.#. #.#.# #.#.# #...# #...#", // m
    "..... ..... #.##. ##..# #...# #...# #...#", // n
    "..... ..... .###. #...# #...# #...# .###.", // o
    "..... ..... ####. #...# ####. #.... #....", // p
    "..... ..... .##.# #..## .#### ....# ....#", // q
    "..... ..... #.##. ##..# #.... #.... #....", // r
    "..... ..... .###. #.... .###. ....# ####.", // s
    ".#... .#... ###.. .#... .#... .#..# ..##.", // t
    "..... ..... #...# #...# #...# #..## .##.#", // u
    "..... ..... #...# #...# #...# .#.#. ..#..", // v
    "..... ..... #...# #...# #.#.# #.#.# .#.#.", // w
    "..... ..... #...# .#.#. ..#.. .#.#. #...#", // x
    "..... ..... #...# #...# .#### ....# .###.", // y
    "..... ..... ##### ...#. ..#.. .#... #####", // z
    "...#. ..#.. ..#.. .#... ..#.. ..#.. ...#.", // {
    "..#.. ..#.. ..#.. ..#.. ..#.. ..#.. ..#..", // |
    ".#... ..#.. ..#.. ...#. ..#.. ..#.. .#...", // }
    "..... ..... .#... #.#.# ...#. ..... .....", // ~
];

/// The glyph of `c`: `?`'s for a character outside printable ASCII.
fn glyph(c: char) -> &'static [u8] {
    let index = match c {
        ' '..='~' => c as usize - 32,
        _ => '?' as usize - 32,
    };
    GLYPHS[index].as_bytes()
}

/// Whether cell (`row`, `column`) of `glyph` is ink.
fn ink(glyph: &[u8], row: usize, column: usize) -> bool {
    glyph[row * 6 + column] == b'#'
}

/// Width in pixels of `text` drawn at `scale`.
pub fn width(text: &str, scale: usize) -> usize {
    text.chars().count() * ADVANCE * scale
}

/// Draws `text` with its top-left corner at pixel (`x`, `y`), each font pixel a square of
/// `scale` pixels in `colour`. What falls outside the image is not drawn.
pub fn draw(image: &mut Image, text: &str, x: usize, y: usize, scale: usize, colour: [u8; 3]) {
    for (k, c) in text.chars().enumerate() {
        let g = glyph(c);
        let left = x + k * ADVANCE * scale;
        for row in 0..HEIGHT {
            for column in 0..5 {
                if ink(g, row, column) {
                    image.fill(left + column * scale, y + row * scale, scale, scale, colour);
                }
            }
        }
    }
}

/// `text` cut to at most `max` characters, the cut marked with "...": at the end, or with
/// `keep_end` at the start (a path's file name is at its end).
pub fn fit(text: &str, max: usize, keep_end: bool) -> String {
    let chars: Vec<char> = text.chars().collect();
    if chars.len() <= max {
        return text.to_string();
    }
    if max <= 3 {
        return ".".repeat(max);
    }
    let kept = max - 3;
    if keep_end {
        format!("...{}", chars[chars.len() - kept..].iter().collect::<String>())
    } else {
        format!("{}...", chars[..kept].iter().collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_is_seven_rows_of_five_cells_and_each_is_its_own() {
        for (k, g) in GLYPHS.iter().enumerate() {
            let rows: Vec<&str> = g.split(' ').collect();
            assert_eq!(rows.len(), HEIGHT, "glyph {k}");
            assert!(rows.iter().all(|r| r.len() == 5 && r.bytes().all(|b| b == b'#' || b == b'.')), "{k}");
        }
        let mut seen = std::collections::HashSet::new();
        for (k, g) in GLYPHS.iter().enumerate() {
            assert!(seen.insert(*g), "glyph of {:?} repeats another", (k as u8 + 32) as char);
        }
        // Every glyph but the space has ink.
        assert!(GLYPHS[1..].iter().all(|g| g.contains('#')));
    }

    #[test]
    fn characters_outside_printable_ascii_are_question_marks() {
        assert_eq!(glyph('\u{1b}'), glyph('?'));
        assert_eq!(glyph('é'), glyph('?'));
        assert_eq!(glyph('\n'), glyph('?'));
        assert_ne!(glyph('A'), glyph('?'));
    }

    #[test]
    fn text_is_cut_with_a_mark_where_asked() {
        assert_eq!(fit("bone.stl", 20, true), "bone.stl");
        assert_eq!(fit("/data/patients/0001/bone.stl", 12, true), ".../bone.stl");
        assert_eq!(fit("abcdefghij", 6, false), "abc...");
        assert_eq!(fit("abcdefghij", 2, false), "..");
    }

    #[test]
    fn drawn_text_has_the_glyph_ink_at_the_scale() {
        let mut image = Image::new(40, 20, [255; 3]);
        draw(&mut image, "I", 2, 3, 2, [0; 3]);
        // 'I': the top row's middle three cells are ink; at scale 2 they start at x 2 + 2.
        assert_eq!(image.pixel(4, 3), [0; 3]);
        assert_eq!(image.pixel(9, 4), [0; 3]);
        assert_eq!(image.pixel(2, 3), [255; 3]);
        let inked = image.rgb.chunks(3).filter(|p| p[0] == 0).count();
        let cells = GLYPHS['I' as usize - 32].matches('#').count();
        assert_eq!(inked, cells * 4);
    }
}
