//! Pictures of meshes, drawn in software: no GPU, no window, no file I/O (the PNG encoder
//! is `io::write_png`). `Preview` lays out three orthographic views with a caption and a
//! scale bar; `raster` draws the triangles; `font` the text.

mod font;
mod preview;
mod raster;

pub use preview::{
    bounds, LegendEntry, Preview, Units, DEFAULT_COLOUR, DEFAULT_SIZE, LEGEND_NAME, MAX_SIZE, MIN_SIZE,
};
pub use raster::BACK_FACE;

/// An 8-bit RGB picture, rows from the top, three bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// A picture of `width` x `height` pixels, all `colour`.
    pub fn new(width: usize, height: usize, colour: [u8; 3]) -> Image {
        Image { width, height, rgb: colour.repeat(width * height) }
    }

    /// Paints the rectangle of `w` x `h` pixels from (`x`, `y`), cut to the picture.
    pub fn fill(&mut self, x: usize, y: usize, w: usize, h: usize, colour: [u8; 3]) {
        let (x1, y1) = ((x.saturating_add(w)).min(self.width), (y.saturating_add(h)).min(self.height));
        for row in y.min(y1)..y1 {
            for column in x.min(x1)..x1 {
                let i = 3 * (row * self.width + column);
                self.rgb[i..i + 3].copy_from_slice(&colour);
            }
        }
    }

    /// The colour of pixel (`x`, `y`).
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}
