//! PNG output for preview pictures: 8-bit RGB, written by the `png` crate with fixed
//! settings (balanced compression, its adaptive filter), so the same pixels give the same
//! bytes. Text chunks carry what made the picture. Not done: other colour types, gamma or
//! colour-profile chunks (the pixels are plain sRGB by intent), interlacing.

use super::{OutputFile, Pending, WriteError};

/// Writes the `width` x `height` picture `rgb` (rows from the top, three bytes a pixel) as a
/// PNG to `file`, with `text` as `tEXt` chunks (keyword, Latin-1 text: characters outside
/// printable ASCII become `?`), and gives it back not yet in place.
///
/// # Errors
/// `CreateFile`, `WriteFile` as `OutputFile::write`.
pub fn write_png(
    file: OutputFile,
    width: usize,
    height: usize,
    rgb: &[u8],
    text: &[(&str, &str)],
) -> Result<Pending, WriteError> {
    debug_assert_eq!(rgb.len(), width * height * 3);
    file.write(|out| {
        let invalid = |e: png::EncodingError| std::io::Error::new(std::io::ErrorKind::InvalidData, e);
        let mut encoder = png::Encoder::new(out, width as u32, height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Balanced);
        for (keyword, value) in text {
            let value: String =
                value.chars().map(|c| if (' '..='~').contains(&c) { c } else { '?' }).collect();
            encoder.add_text_chunk((*keyword).to_string(), value).map_err(invalid)?;
        }
        let mut writer = encoder.write_header().map_err(invalid)?;
        writer.write_image_data(rgb).map_err(invalid)?;
        writer.finish().map_err(invalid)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_picture_reads_back_with_its_pixels_and_text() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7) as u8).collect();
        let file = OutputFile::prepare(&path).unwrap();
        write_png(file, 4, 3, &rgb, &[("Software", "mcube"), ("Title", "a\u{1b}[31mb")])
            .unwrap()
            .commit()
            .unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let texts: Vec<(String, String)> = reader
            .info()
            .uncompressed_latin1_text
            .iter()
            .map(|t| (t.keyword.clone(), t.text.clone()))
            .collect();
        assert_eq!(texts, [("Software".into(), "mcube".into()), ("Title".into(), "a?[31mb".into())]);
        let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
        let frame = reader.next_frame(&mut buffer).unwrap();
        assert_eq!((frame.width, frame.height, frame.color_type), (4, 3, png::ColorType::Rgb));
        assert_eq!(&buffer[..frame.buffer_size()], &rgb[..]);
    }
}
