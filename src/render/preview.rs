//! The preview picture: three orthographic views of a mesh side by side, anterior, left
//! lateral and superior, with the caption (a title line above, a summary line below) and a
//! scale bar.
//!
//! The views are fixed for a mesh in LPS millimetres (mcube's internal frame; a mesh
//! written in RAS is the same body): anterior looks at the patient's face, the patient's
//! left on the picture's right (radiological convention), superior up; left lateral looks
//! at the patient's left side, anterior on the picture's left, superior up; superior looks
//! down on the head, anterior up, the patient's right on the picture's right. A mesh in
//! sample index units gets the same views of its i, j, k axes, named by them.
//!
//! One scale for all three views (so the bar measures each), chosen so the mesh's box fits
//! every panel with a margin; each view centred on the box. The framing box is given up
//! front (`new`), so the parts of a label map can be drawn one by one as they are made, in
//! any order and on any thread: the picture does not depend on either (`raster`). Text is
//! `font`'s; the caller gives it, already composed.

use super::font;
use super::raster::{self, Canvas, Panel, View};
use super::Image;
use crate::mesh::Mesh;

/// The picture's size when none is asked for: 1200 x 400 pixels.
pub const DEFAULT_SIZE: (usize, usize) = (1200, 400);
/// The smallest picture (width, height) that still has room for its caption.
pub const MIN_SIZE: (usize, usize) = (240, 120);
/// The largest (a canvas takes 16 bytes a pixel, one per thread drawing).
pub const MAX_SIZE: (usize, usize) = (6000, 2000);
/// A mesh's colour when it has none of its own: a pale bone.
pub const DEFAULT_COLOUR: [u8; 3] = [214, 206, 188];

const BACKGROUND: [u8; 3] = [255, 255, 255];
const PANEL: [u8; 3] = [240, 240, 240];
const INK: [u8; 3] = [25, 25, 25];
const VIEW_NAME: [u8; 3] = [100, 100, 100];

/// What a mesh's coordinates measure, for the scale bar and the views' names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// LPS patient coordinates, mm.
    Millimetres,
    /// Sample index units.
    Voxels,
}

/// The three views: anterior, left lateral, superior (LPS: x left, y posterior, z up).
const VIEWS: [View; 3] = [
    View { right: (0, 1.0), up: (2, 1.0), toward: (1, -1.0) },
    View { right: (1, 1.0), up: (2, 1.0), toward: (0, 1.0) },
    View { right: (0, -1.0), up: (1, -1.0), toward: (2, 1.0) },
];

/// The views' names in patient units and in index units.
const NAMES_MM: [&str; 3] = ["anterior", "left", "superior"];
const NAMES_VOXEL: [&str; 3] = ["i right, k up", "j right, k up", "-i right, -j up"];

/// The box of `mesh`'s finite positions, `None` when it has none.
pub fn bounds(mesh: &Mesh) -> Option<([f32; 3], [f32; 3])> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in mesh.positions.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo[0] <= hi[0]).then_some((lo, hi))
}

/// A picture being drawn: the panels, framed on a box, and the canvas.
pub struct Preview {
    width: usize,
    height: usize,
    /// Font pixel size in picture pixels.
    text: usize,
    panels: [Panel; 3],
    units: Units,
    canvas: Canvas,
}

impl Preview {
    /// An empty picture of `width` x `height` pixels (each brought into `MIN_SIZE` ..=
    /// `MAX_SIZE`) framed on `bounds` (a mesh's box in its own coordinates; `None` for an
    /// empty mesh, which leaves the panels empty).
    ///
    /// # Cost
    /// 16 bytes per pixel.
    pub fn new(width: usize, height: usize, bounds: Option<([f32; 3], [f32; 3])>, units: Units) -> Preview {
        let width = width.clamp(MIN_SIZE.0, MAX_SIZE.0);
        let height = height.clamp(MIN_SIZE.1, MAX_SIZE.1);
        let text = (height / 200).max(1);
        let band = band(text);
        let panel_width = width / 3;
        let (y0, y1) = (band, height - band);
        let margin = 4 * text;
        let top = margin + (font::HEIGHT + 2) * text;
        let inner_w = panel_width.saturating_sub(2 * margin).max(1) as f32;
        let inner_h = (y1 - y0).saturating_sub(top + margin).max(1) as f32;
        let (lo, hi) = bounds.unwrap_or(([0.0; 3], [0.0; 3]));
        let extent = |k: usize| f64::from(hi[k]) - f64::from(lo[k]);
        let centre = |k: usize| (f64::from(hi[k]) + f64::from(lo[k])) / 2.0;
        let fits = VIEWS.iter().fold(f64::INFINITY, |s, v| {
            let across = f64::from(inner_w) / extent(v.right.0);
            let down = f64::from(inner_h) / extent(v.up.0);
            s.min(across).min(down)
        });
        let scale = if fits.is_finite() && fits > 0.0 { fits } else { 1.0 };
        let panels = [0, 1, 2].map(|i| {
            let view = VIEWS[i];
            let x0 = i * panel_width;
            let cx = x0 as f64 + margin as f64 + f64::from(inner_w) / 2.0;
            let cy = (y0 + top) as f64 + f64::from(inner_h) / 2.0;
            let (r, u) =
                (f64::from(view.right.1) * centre(view.right.0), f64::from(view.up.1) * centre(view.up.0));
            Panel {
                view,
                x0,
                y0,
                x1: x0 + panel_width,
                y1,
                scale: scale as f32,
                origin: [(cx - r * scale) as f32, (cy + u * scale) as f32],
            }
        });
        Preview { width, height, text, panels, units, canvas: Canvas::new(width, height) }
    }

    /// The picture's size (after `new` brought it into range).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Pixels per mesh unit, in every view.
    pub fn scale(&self) -> f32 {
        self.panels[0].scale
    }

    /// Draws `mesh` in `colour`, as part number `part` (at equal depth, a smaller part
    /// number is in front), on the threads of the current pool.
    pub fn draw(&mut self, mesh: &Mesh, part: u32, colour: [u8; 3]) {
        raster::draw_parallel(&mut self.canvas, &self.panels, mesh, part, colour);
    }

    /// `draw` on the calling thread only (for a caller that draws from several threads
    /// in turn, holding a lock).
    pub fn draw_serial(&mut self, mesh: &Mesh, part: u32, colour: [u8; 3]) {
        raster::draw(&mut self.canvas, &self.panels, mesh, 0..mesh.triangles.len(), part, colour);
    }

    /// Whether a triangle covers pixel (`x`, `y`).
    pub fn covered(&self, x: usize, y: usize) -> bool {
        self.canvas.covered(x, y)
    }

    /// The finished picture, with `title` on the line above the views (cut at its start
    /// to fit: a path's end says most) and `summary` on the line below (cut at its end),
    /// the views' names, the scale bar and, at the right of the title's line, `legend`: a
    /// swatch and a name per part (names cut at `LEGEND_NAME` characters; the entries that
    /// do not fit in two thirds of the line are counted, "+3 more").
    pub fn finish(self, title: &str, summary: &str, legend: &[LegendEntry]) -> Image {
        let mut image = Image::new(self.width, self.height, BACKGROUND);
        let k = self.text;
        let names = if self.units == Units::Millimetres { NAMES_MM } else { NAMES_VOXEL };
        for p in &self.panels {
            // A pixel between the panels stays white.
            image.fill(p.x0 + 1, p.y0, p.x1 - p.x0 - 2, p.y1 - p.y0, PANEL);
        }
        self.canvas.paint(&mut image);
        for (p, name) in self.panels.iter().zip(names) {
            font::draw(&mut image, name, p.x0 + 4 * k, p.y0 + 3 * k, k, VIEW_NAME);
        }
        let band = band(k);
        let line = |row: usize| row + (band - font::HEIGHT * k) / 2;
        let columns = |pixels: usize| pixels / (font::ADVANCE * k);
        let title_end = self.legend(&mut image, legend, line(0));
        let title = font::fit(title, columns(title_end.saturating_sub(4 * k)), true);
        font::draw(&mut image, &title, 4 * k, line(0), k, INK);
        let bottom = self.height - band;
        let summary_end = self.scale_bar(&mut image, bottom, band).saturating_sub(6 * k);
        let summary = font::fit(summary, columns(summary_end.saturating_sub(4 * k)), false);
        font::draw(&mut image, &summary, 4 * k, line(bottom), k, INK);
        image
    }

    /// Draws the legend right-aligned on the text row `row` of the title's band, and gives
    /// the column the title must end before (the picture's width less its margin when
    /// there is no legend).
    fn legend(&self, image: &mut Image, legend: &[LegendEntry], row: usize) -> usize {
        let k = self.text;
        let end = self.width.saturating_sub(4 * k);
        if legend.is_empty() {
            return end;
        }
        let names: Vec<String> = legend.iter().map(|e| font::fit(&e.name, LEGEND_NAME, false)).collect();
        let swatch = font::HEIGHT * k;
        let gap = font::ADVANCE * k;
        let entry = |name: &String| swatch + gap + font::width(name, k);
        // The widths of the first n entries, so that trying every count is linear.
        let mut prefix = vec![0usize; names.len() + 1];
        for (i, name) in names.iter().enumerate() {
            prefix[i + 1] = prefix[i] + entry(name);
        }
        let more = |hidden: usize| format!("+{hidden} more");
        let total = |shown: usize| {
            let entries = prefix[shown] + 2 * gap * shown.saturating_sub(1);
            match legend.len() - shown {
                0 => entries,
                hidden if shown == 0 => font::width(&more(hidden), k),
                hidden => entries + 2 * gap + font::width(&more(hidden), k),
            }
        };
        let room = end.saturating_sub(4 * k) * 2 / 3;
        let shown = (0..=legend.len()).rev().find(|&n| total(n) <= room).unwrap_or(0);
        if total(shown) > room {
            return end;
        }
        let start = end - total(shown);
        let mut x = start;
        for (e, name) in legend.iter().zip(&names).take(shown) {
            image.fill(x, row, swatch, swatch, e.colour);
            font::draw(image, name, x + swatch + gap, row, k, INK);
            x += entry(name) + 2 * gap;
        }
        if shown < legend.len() {
            font::draw(image, &more(legend.len() - shown), x, row, k, INK);
        }
        start.saturating_sub(2 * gap)
    }

    /// Draws the scale bar at the right of the band from row `top`, about a quarter of a
    /// panel long, and gives the column where its label starts (the picture's width when
    /// there is no bar: a mesh with no extent).
    fn scale_bar(&self, image: &mut Image, top: usize, band: usize) -> usize {
        let k = self.text;
        let scale = f64::from(self.scale());
        let panel = (self.panels[0].x1 - self.panels[0].x0) as f64;
        let Some((length, decimals)) = nice_length(panel / 4.0 / scale) else { return self.width };
        let pixels = (length * scale).round() as usize;
        let end = self.width - 4 * k;
        if pixels == 0 || pixels + 4 * k >= end {
            return self.width;
        }
        let start = end - pixels;
        let middle = top + band / 2;
        image.fill(start, middle - k / 2, pixels, k.max(1), INK);
        image.fill(start, middle - 2 * k, k, 4 * k, INK);
        image.fill(end - k, middle - 2 * k, k, 4 * k, INK);
        let unit = if self.units == Units::Millimetres { "mm" } else { "voxels" };
        let label = format!("{length:.decimals$} {unit}");
        let label_start = start.saturating_sub(3 * k + font::width(&label, k));
        font::draw(image, &label, label_start, top + (band - font::HEIGHT * k) / 2, k, INK);
        label_start
    }
}

/// One entry of a picture's legend: a part's name and the colour it is drawn in.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LegendEntry {
    /// The name, as given (cut to `LEGEND_NAME` characters when drawn).
    pub name: String,
    /// The colour.
    pub colour: [u8; 3],
}

/// The most characters of a legend entry's name that are drawn.
pub const LEGEND_NAME: usize = 24;

/// Height of the caption's bands for a font pixel of `k`.
fn band(k: usize) -> usize {
    (font::HEIGHT + 6) * k
}

/// The largest of 1, 2 and 5 times a power of ten that is at most `most`, with the
/// decimals it needs; `None` when `most` is not a positive finite number.
fn nice_length(most: f64) -> Option<(f64, usize)> {
    if !(most.is_finite() && most > 0.0) {
        return None;
    }
    let exponent = most.log10().floor() as i32;
    let power = 10f64.powi(exponent);
    let mantissa = [5.0, 2.0, 1.0].into_iter().find(|&m| m * power <= most).unwrap_or(1.0);
    Some((mantissa * power, (-exponent).max(0) as usize))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scale_bar_is_one_two_or_five_times_a_power_of_ten() {
        assert_eq!(nice_length(73.0), Some((50.0, 0)));
        assert_eq!(nice_length(20.0), Some((20.0, 0)));
        assert_eq!(nice_length(1.9), Some((1.0, 0)));
        assert_eq!(nice_length(0.31), Some((0.2, 1)));
        assert_eq!(nice_length(0.0), None);
        assert_eq!(nice_length(f64::INFINITY), None);
    }

    #[test]
    fn the_views_are_right_handed() {
        for v in VIEWS {
            let axis = |(k, s): (usize, f32)| {
                let mut a = [0.0f32; 3];
                a[k] = s;
                a
            };
            let (r, u, t) = (axis(v.right), axis(v.up), axis(v.toward));
            let cross = [r[1] * u[2] - r[2] * u[1], r[2] * u[0] - r[0] * u[2], r[0] * u[1] - r[1] * u[0]];
            assert_eq!(cross, t, "{v:?}");
        }
    }

    #[test]
    fn the_legend_shows_each_part_in_its_colour_right_of_the_title_and_counts_the_rest() {
        let entry = |i: usize| LegendEntry { name: format!("part {i}"), colour: [(5 * i) as u8, 200, 7] };
        let band_pixels = |image: &Image, colour: [u8; 3]| {
            let rows = 0..band(image.height / 200);
            rows.flat_map(|y| (0..image.width).map(move |x| (x, y)))
                .filter(|&(x, y)| image.pixel(x, y) == colour)
                .count()
        };
        let three: Vec<LegendEntry> = (1..=3).map(entry).collect();
        let image = Preview::new(1200, 400, None, Units::Millimetres).finish("scan -> parts.3mf", "", &three);
        // Each swatch is a square of the font's height (scale 2 at 400 rows), in the right half.
        for e in &three {
            assert_eq!(band_pixels(&image, e.colour), (font::HEIGHT * 2).pow(2), "{e:?}");
        }
        let first_swatch =
            (0..image.width).find(|&x| image.pixel(x, band(2) / 2) == three[0].colour).unwrap();
        assert!(first_swatch > 600, "{first_swatch}");
        // The title is still there, at the left.
        assert!((0..200).any(|x| image.pixel(x, band(2) / 2) == INK));
        // Fifty do not fit: the first ones are shown, the rest counted.
        let fifty: Vec<LegendEntry> = (1..=50).map(entry).collect();
        let image = Preview::new(1200, 400, None, Units::Millimetres).finish("t", "", &fifty);
        let shown = fifty.iter().filter(|e| band_pixels(&image, e.colour) > 0).count();
        assert!(shown > 3 && shown < 50, "{shown}");
        assert!(fifty[..shown].iter().all(|e| band_pixels(&image, e.colour) > 0), "a prefix is shown");
        // No room at all (the smallest picture): no legend, and no panic.
        Preview::new(240, 120, None, Units::Millimetres).finish("t", "", &fifty);
    }

    #[test]
    fn sizes_are_brought_into_range_and_an_empty_mesh_gives_empty_panels() {
        let preview = Preview::new(10, 100_000, None, Units::Millimetres);
        assert_eq!(preview.size(), (MIN_SIZE.0, MAX_SIZE.1));
        let image = Preview::new(300, 150, None, Units::Voxels).finish("empty", "0 triangles", &[]);
        assert_eq!((image.width, image.height, image.rgb.len()), (300, 150, 300 * 150 * 3));
    }
}
