//! Colours of the parts a file holds: 8-bit sRGB with alpha (`Rgba`), the palette that
//! colours a label no file gave a colour (`palette`), and the parts of a mesh written as
//! several (`Part`).
//!
//! The palette is a formula, not a table: label n gets the hue `n x 0.381966` turns (the
//! golden angle, 137.5 degrees, so neighbouring labels are far apart on the colour wheel)
//! at saturation 0.5 and value 0.9 (HSV, converted to RGB as Smith (1978) gives it), and is
//! opaque. A label's colour depends on its value alone, not on which other labels are
//! present. Label 0 would be red; it is the background and never a part.

use std::ops::Range;

/// An sRGB colour with alpha, 8 bits a channel (255 is opaque).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rgba(pub [u8; 4]);

impl Rgba {
    /// `#RRGGBBAA`, as 3MF's `displaycolor` takes it.
    pub fn hex(self) -> String {
        let [r, g, b, a] = self.0;
        format!("#{r:02X}{g:02X}{b:02X}{a:02X}")
    }

    /// The channels in [0, 1] (alpha last).
    pub fn unit(self) -> [f64; 4] {
        self.0.map(|c| f64::from(c) / 255.0)
    }

    /// The colour of channels in [0, 1] (rounded to 8 bits; values outside are clamped).
    pub fn from_unit(channels: [f64; 4]) -> Rgba {
        Rgba(channels.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
    }
}

/// The palette colour of `label` (see the module comment).
pub fn palette(label: i64) -> Rgba {
    const TURN: f64 = 0.381_966_011_250_105_1; // 1 - 1/phi: the golden angle in turns
    let hue = (label as f64 * TURN).rem_euclid(1.0);
    let (s, v) = (0.5, 0.9);
    let sector = hue * 6.0;
    let i = sector.floor();
    let f = sector - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i as u8 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    Rgba::from_unit([r, g, b, 1.0])
}

/// One named part of a mesh written as several (a label of a label map): its vertices and
/// its triangles are contiguous ranges of the mesh's, and its triangles use its own
/// vertices only.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// Its name, as given (writers escape it for their format).
    pub name: String,
    /// Its colour, when known.
    pub colour: Option<Rgba>,
    /// Its vertices, indices into the mesh's positions.
    pub vertices: Range<usize>,
    /// Its triangles, indices into the mesh's triangles.
    pub triangles: Range<usize>,
}

/// `name` as one word of a text format's line (an OBJ group or material, a PLY comment):
/// white space and control characters become `_`, and with `ascii` so does every character
/// beyond ASCII; an empty name is `part`.
pub(super) fn word(name: &str, ascii: bool) -> String {
    let word: String = name
        .chars()
        .map(|c| if c.is_whitespace() || c.is_control() || (ascii && !c.is_ascii()) { '_' } else { c })
        .collect();
    if word.is_empty() {
        "part".into()
    } else {
        word
    }
}

/// The words (`word`) of `parts`' names, made unique: a word taken already gets `_<k>`
/// (`k` the part's position, from 1).
pub(super) fn unique_words(parts: &[Part], ascii: bool) -> Vec<String> {
    let mut used = std::collections::HashSet::new();
    parts
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let mut w = word(&p.name, ascii);
            if !used.insert(w.clone()) {
                w = format!("{w}_{}", k + 1);
                used.insert(w.clone());
            }
            w
        })
        .collect()
}

impl Part {
    /// A mesh of `vertices` and `triangles` as one part named `name` of `colour`.
    pub fn whole(name: &str, colour: Rgba, vertices: usize, triangles: usize) -> Part {
        Part { name: name.to_string(), colour: Some(colour), vertices: 0..vertices, triangles: 0..triangles }
    }
}

/// Colours by tissue name, for a single mesh (`--color bone`): mcube's own choice of
/// shades, opaque.
pub const TISSUE_COLOURS: &[(&str, Rgba)] = &[
    ("bone", Rgba([232, 220, 192, 255])),
    ("skin", Rgba([224, 172, 140, 255])),
    ("muscle", Rgba([176, 74, 60, 255])),
    ("fat", Rgba([240, 208, 112, 255])),
    ("vessel", Rgba([192, 32, 32, 255])),
    ("teeth", Rgba([244, 241, 230, 255])),
    ("brain", Rgba([230, 180, 180, 255])),
    ("lung", Rgba([216, 160, 160, 255])),
    ("cartilage", Rgba([168, 200, 216, 255])),
];

/// The colour of vertex `v` of a mesh made of `parts` (in vertex order): its part's.
pub(super) fn vertex_colour(parts: &[Part], v: usize) -> Rgba {
    let k = parts.partition_point(|p| p.vertices.end <= v);
    parts.get(k).and_then(|p| p.colour).unwrap_or(Rgba([255; 4]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_palette_is_opaque_distinct_for_neighbours_and_fixed() {
        let colours: Vec<Rgba> = (1..=64).map(palette).collect();
        for (i, c) in colours.iter().enumerate() {
            assert_eq!(c.0[3], 255);
            // Value 0.9, saturation 0.5: the largest channel is 230, the smallest 115.
            let (hi, lo) = (c.0[..3].iter().max().copied(), c.0[..3].iter().min().copied());
            assert_eq!((hi, lo), (Some(230), Some(115)), "label {}", i + 1);
            if let Some(next) = colours.get(i + 1) {
                let d: i32 = c.0.iter().zip(next.0).map(|(&a, b)| (i32::from(a) - i32::from(b)).abs()).sum();
                assert!(d > 100, "labels {} and {} look alike", i + 1, i + 2);
            }
        }
        // Hue 0.381966 turns (sector 2, f = 0.29): (115, 230, 148).
        assert_eq!(palette(1), Rgba([115, 230, 148, 255]));
        assert_eq!(palette(-3), palette(-3));
        assert_eq!(Rgba([255, 0, 16, 128]).hex(), "#FF001080");
    }

    #[test]
    fn a_vertex_takes_its_part_colour() {
        let part = |v: Range<usize>, c| Part { name: String::new(), colour: c, vertices: v, triangles: 0..0 };
        let parts = [part(0..3, Some(Rgba([1, 2, 3, 4]))), part(3..5, None), part(5..9, Some(Rgba([9; 4])))];
        assert_eq!(vertex_colour(&parts, 2), Rgba([1, 2, 3, 4]));
        assert_eq!(vertex_colour(&parts, 3), Rgba([255; 4]));
        assert_eq!(vertex_colour(&parts, 8), Rgba([9; 4]));
    }
}
