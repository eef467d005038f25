//! The preview picture (`--preview`, docs/preview.md), from the command as a user runs it,
//! read back with the png crate's decoder: each view's silhouette of two blocks has the
//! blocks' extents in mm at the scale the report states, the small block appears where its
//! patient direction says in every view (the label map's and the kept parts', told apart by
//! colour, with their legend), faces seen from behind show red only where a surface is open,
//! the bytes do not depend on the thread count, and a picture is never left by a run that
//! failed or named a wrong path.

use crate::util::*;
use serde_json::Value;

/// Samples per axis and spacing (mm) of the two-block volumes.
const DIMS: [usize; 3] = [72, 24, 12];
const SPACING: &str = "0.5,1,2";

/// Block A: voxels x 8..=63, y `a_y0`..=19, z 1..=4, i.e. x 3.75..31.75 mm, y up to 19.5 mm,
/// z 1..9 mm. Block B, the marker, above A's +x (patient left), -y (anterior) end: voxels
/// x 52..=63, y 4..=9, z 7..=9, i.e. x 25.75..31.75, y 3.5..9.5, z 13..19 mm. A sample is 1
/// in A, `b` in B.
fn blocks(a_y0: usize, b: u8) -> Vec<u8> {
    let mut v = vec![0u8; DIMS.iter().product()];
    for z in 0..DIMS[2] {
        for y in 0..DIMS[1] {
            for x in 0..DIMS[0] {
                let label = if (8..=63).contains(&x) && (a_y0..=19).contains(&y) && (1..=4).contains(&z) {
                    1
                } else if (52..=63).contains(&x) && (4..=9).contains(&y) && (7..=9).contains(&z) {
                    b
                } else {
                    continue;
                };
                v[(z * DIMS[1] + y) * DIMS[0] + x] = label;
            }
        }
    }
    v
}

/// The union of both blocks' boxes (A from y 4), mm.
const LO: [f64; 3] = [3.75, 3.5, 1.0];
const HI: [f64; 3] = [31.75, 19.5, 19.0];
/// The marker's centre, mm.
const MARK: [f64; 3] = [28.75, 6.5, 16.0];

/// Writes `blocks(a_y0, b)` as `name` (u8 samples) and gives the flags that read it.
fn write_blocks(cli: &Cli, name: &'static str, a_y0: usize, b: u8) -> Vec<&'static str> {
    std::fs::write(cli.path(name), blocks(a_y0, b)).unwrap();
    vec![name, "--dims", "72,24,12", "--dtype", "u8", "--spacing", SPACING]
}

fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(extra).copied().collect()
}

fn report(cli: &Cli, name: &str) -> Value {
    serde_json::from_slice(&std::fs::read(cli.path(name)).unwrap()).unwrap()
}

/// A decoded 8-bit RGB picture and its text chunks.
struct Picture {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
    text: Vec<(String, String)>,
}

impl Picture {
    fn read(path: &std::path::Path) -> Picture {
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let text = reader
            .info()
            .uncompressed_latin1_text
            .iter()
            .map(|t| (t.keyword.clone(), t.text.clone()))
            .collect();
        let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
        let frame = reader.next_frame(&mut rgb).unwrap();
        assert_eq!((frame.color_type, frame.bit_depth), (png::ColorType::Rgb, png::BitDepth::Eight));
        rgb.truncate(frame.buffer_size());
        Picture { width: frame.width as usize, height: frame.height as usize, rgb, text }
    }

    fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The height of the title's and the caption's bands: the font's 7 rows and 6 of
    /// margin, at one font pixel per 200 rows of the picture.
    fn band(&self) -> usize {
        13 * (self.height / 200).max(1)
    }

    /// The pixels of panel `k` (0 anterior, 1 left, 2 superior: the thirds of the picture,
    /// between the title's and the caption's bands) for which `keep` holds, as (column
    /// within the panel, row).
    fn select(&self, k: usize, keep: impl Fn([u8; 3]) -> bool) -> Vec<(usize, usize)> {
        let third = self.width / 3;
        let mut out = Vec::new();
        for y in self.band()..self.height - self.band() {
            for x in k * third..(k + 1) * third {
                if keep(self.pixel(x, y)) {
                    out.push((x - k * third, y));
                }
            }
        }
        out
    }

    /// How many pixels of the title's band (where the legend is) are exactly `colour`.
    fn in_title_band(&self, colour: [u8; 3]) -> usize {
        (0..self.band())
            .flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .filter(|&(x, y)| self.pixel(x, y) == colour)
            .count()
    }

    /// The pixels of panel `k` a mesh covers: every pixel that is not grey (the
    /// background, the panels and the text are; every mesh colour here is not).
    fn covered(&self, k: usize) -> Vec<(usize, usize)> {
        self.select(k, |[r, g, b]| !(r == g && g == b))
    }
}

/// Asserts that the centroid of `marker`'s pixels in panel `k` lies where the marker's
/// centre is, within 5 % of the extent of the `covered` pixels.
fn assert_marker_centred(k: usize, covered: &[(usize, usize)], marker: &[(usize, usize)]) {
    let ([x0, x1], [y0, y1]) = extent(covered);
    let c = centroid(marker);
    let f = [(c[0] - x0 as f64) / (x1 - x0) as f64, (c[1] - y0 as f64) / (y1 - y0) as f64];
    let want = fraction(k, MARK);
    assert!(
        (f[0] - want[0]).abs() < 0.05 && (f[1] - want[1]).abs() < 0.05,
        "view {k}: the marker's centroid at {f:?}, its centre at {want:?}"
    );
}

/// The smallest and largest column and row of `pixels`.
fn extent(pixels: &[(usize, usize)]) -> ([usize; 2], [usize; 2]) {
    assert!(!pixels.is_empty(), "no pixel");
    let xs = pixels.iter().map(|p| p.0);
    let ys = pixels.iter().map(|p| p.1);
    ([xs.clone().min().unwrap(), xs.max().unwrap()], [ys.clone().min().unwrap(), ys.max().unwrap()])
}

/// The centroid of `pixels`.
fn centroid(pixels: &[(usize, usize)]) -> [f64; 2] {
    let n = pixels.len() as f64;
    let sx: f64 = pixels.iter().map(|p| p.0 as f64).sum();
    let sy: f64 = pixels.iter().map(|p| p.1 as f64).sum();
    [sx / n, sy / n]
}

/// For each view: the mesh axes (and whether they run reversed) along the picture's right
/// and down. Anterior: x right, z up; left: y right, z up; superior: -x right, -y up.
const VIEWS: [((usize, bool), (usize, bool)); 3] =
    [((0, false), (2, true)), ((1, false), (2, true)), ((0, true), (1, false))];

/// Where `p` (mm) falls in view `k`'s covered box, as fractions (0 left/top, 1 right/bottom).
fn fraction(k: usize, p: [f64; 3]) -> [f64; 2] {
    let along = |(axis, reversed): (usize, bool)| {
        let t = (p[axis] - LO[axis]) / (HI[axis] - LO[axis]);
        if reversed {
            1.0 - t
        } else {
            t
        }
    };
    [along(VIEWS[k].0), along(VIEWS[k].1)]
}

/// The covered box of view `k` spans the blocks' extents at `scale` pixels per mm (within
/// the pixel-centre sampling), and lies inside its panel.
fn assert_silhouettes(picture: &Picture, scale: f64) {
    for k in 0..3 {
        let covered = picture.covered(k);
        let ([x0, x1], [y0, y1]) = extent(&covered);
        let ((right, _), (down, _)) = VIEWS[k];
        let (w, h) = ((x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64);
        let (want_w, want_h) = ((HI[right] - LO[right]) * scale, (HI[down] - LO[down]) * scale);
        assert!((w - want_w).abs() <= 1.5, "view {k}: {w} pixels wide, the blocks {want_w}");
        assert!((h - want_h).abs() <= 1.5, "view {k}: {h} pixels high, the blocks {want_h}");
        assert!(x0 > 0 && x1 + 1 < picture.width / 3, "view {k} fills its panel to the edge");
    }
}

#[test]
fn each_view_shows_the_blocks_at_the_stated_scale_with_the_marker_where_its_direction_says() {
    let cli = Cli::new();
    let input = write_blocks(&cli, "blocks.raw", 4, 1);
    let run = cli.run(&with(
        &input,
        &["--iso", "0.5", "-o", "blocks.stl", "--preview", "blocks.png", "--report", "r.json", "-v"],
    ));
    assert_eq!(run.code, 0, "{run}");
    assert!(run.stderr.contains("preview 1200x400 -> blocks.png"), "{run}");
    let r = report(&cli, "r.json");
    let p = &r["preview"];
    assert_eq!(
        (p["path"].as_str(), p["width"].as_u64(), p["height"].as_u64()),
        (Some("blocks.png"), Some(1200), Some(400))
    );
    assert_eq!(p["bytes"].as_u64(), Some(std::fs::metadata(cli.path("blocks.png")).unwrap().len()));
    let scale = p["pixels_per_unit"].as_f64().unwrap();
    let picture = Picture::read(&cli.path("blocks.png"));
    assert_eq!((picture.width, picture.height), (1200, 400));
    assert_silhouettes(&picture, scale);
    // The scale is the largest at which the blocks fit: one view fills most of its panel.
    let fill = (0..3)
        .map(|k| {
            let ([x0, x1], [y0, y1]) = extent(&picture.covered(k));
            ((x1 - x0) as f64 / 400.0).max((y1 - y0) as f64 / 400.0)
        })
        .fold(0.0, f64::max);
    assert!(fill > 0.7, "the largest view fills {fill} of its panel");
    // The marker stands over A's left anterior end: covered there, not at the mirror image,
    // in the anterior and left views (seen from above it lies on A).
    for k in [0, 1] {
        let covered = picture.covered(k);
        let ([x0, x1], [y0, y1]) = extent(&covered);
        let at = |f: [f64; 2]| {
            let x = x0 as f64 + f[0] * (x1 - x0) as f64;
            let y = y0 as f64 + f[1] * (y1 - y0) as f64;
            covered.contains(&(x.round() as usize, y.round() as usize))
        };
        let mark = fraction(k, MARK);
        assert!(at(mark), "view {k}: the marker is not at {mark:?}");
        assert!(!at([1.0 - mark[0], mark[1]]), "view {k}: the marker's mirror image is covered");
    }
    // A closed, outward mesh shows no face from behind (dark red: red far above green).
    for k in 0..3 {
        let back = picture.select(k, |[r, g, _]| u16::from(r) > 2 * u16::from(g) + 10);
        assert!(back.is_empty(), "view {k}: {} pixels of faces seen from behind", back.len());
    }
    let text: Vec<(&str, &str)> = picture.text.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    assert_eq!(text[1], ("Title", "blocks.raw -> blocks.stl"));
    assert!(
        text[2].1.starts_with("iso 0.5 | ") && text[2].1.ends_with("| closed, manifold, oriented"),
        "{text:?}"
    );
    assert!(text[0].1.starts_with("mcube "));
}

#[test]
fn a_label_map_is_drawn_in_its_colours_and_the_marker_is_found_in_every_view() {
    let cli = Cli::new();
    let input = write_blocks(&cli, "labels.raw", 4, 2);
    std::fs::write(cli.path("colours.txt"), "1 block 200 60 60\n2 marker 60 60 200\n").unwrap();
    let args = ["--labels", "--label-names", "colours.txt", "-o", "parts.ply", "--preview", "p.png"];
    let run = cli.run(&with(&input, &with(&args, &["--report", "r.json"])));
    assert_eq!(run.code, 0, "{run}");
    let r = report(&cli, "r.json");
    let scale = r["preview"]["pixels_per_unit"].as_f64().unwrap();
    let picture = Picture::read(&cli.path("p.png"));
    assert_silhouettes(&picture, scale);
    let blue = |[r, _, b]: [u8; 3]| u16::from(b) > u16::from(r) + 40;
    let red = |[r, _, b]: [u8; 3]| u16::from(r) > u16::from(b) + 40;
    for k in 0..3 {
        let covered = picture.covered(k);
        let marker = picture.select(k, blue);
        let block = picture.select(k, red);
        assert!(!marker.is_empty() && !block.is_empty(), "view {k}");
        assert_eq!(marker.len() + block.len(), covered.len(), "view {k}: a pixel of neither colour");
        assert_marker_centred(k, &covered, &marker);
    }
    let caption = &picture.text[2].1;
    assert!(
        caption.starts_with("2 labels | ") && caption.ends_with("every mesh passed its check"),
        "{caption}"
    );
    // The legend: a swatch of each label's colour (unshaded) on the title's line.
    for colour in [[200, 60, 60], [60, 60, 200]] {
        assert_eq!(picture.in_title_band(colour), 14 * 14, "the legend's swatch of {colour:?}");
    }
    // The same picture for a folder of the labels' files, and for any thread count.
    let folder = cli.run(&with(
        &input,
        &["--labels", "--label-names", "colours.txt", "-o", "parts/", "--preview", "f.png", "--threads", "1"],
    ));
    assert_eq!(folder.code, 0, "{folder}");
    let f = Picture::read(&cli.path("f.png"));
    // Below the title (which names the output): the same pixels.
    let below = 3 * picture.width * (picture.height / 10);
    assert_eq!(f.rgb[below..], picture.rgb[below..], "the folder's picture differs from the one file's");
}

#[test]
fn the_largest_parts_are_drawn_in_their_colours_with_a_legend() {
    // The two blocks apart (value 1 both): --keep-largest 2 keeps both, the block as part 1
    // and the marker as part 2, each in its palette colour.
    let cli = Cli::new();
    let input = write_blocks(&cli, "two.raw", 4, 1);
    let args =
        ["--iso", "0.5", "--keep-largest", "2", "-o", "two.ply", "--preview", "p.png", "--report", "r.json"];
    let run = cli.run(&with(&input, &args));
    assert_eq!(run.code, 0, "{run}");
    let r = report(&cli, "r.json");
    let parts = r["output"]["parts"].as_array().unwrap();
    let colour = |k: usize| -> [u8; 3] {
        let hex = parts[k]["colour"].as_str().unwrap();
        [1, 3, 5].map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
    };
    let (block, marker) = (colour(0), colour(1));
    assert_ne!(block, marker);
    let picture = Picture::read(&cli.path("p.png"));
    assert_silhouettes(&picture, r["preview"]["pixels_per_unit"].as_f64().unwrap());
    // A shaded pixel is its colour scaled: nearer in chromaticity to its part's colour.
    let chroma = |c: [u8; 3]| {
        let sum = f64::from(c[0]) + f64::from(c[1]) + f64::from(c[2]) + 1e-9;
        [f64::from(c[0]) / sum, f64::from(c[1]) / sum]
    };
    let distance = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let is_marker = |c: [u8; 3]| distance(chroma(c), chroma(marker)) < distance(chroma(c), chroma(block));
    for k in 0..3 {
        let covered = picture.covered(k);
        let mark = picture.select(k, |c| !(c[0] == c[1] && c[1] == c[2]) && is_marker(c));
        assert!(
            !mark.is_empty() && mark.len() < covered.len(),
            "view {k}: {} of {}",
            mark.len(),
            covered.len()
        );
        assert_marker_centred(k, &covered, &mark);
    }
    for c in [block, marker] {
        assert_eq!(picture.in_title_band(c), 14 * 14, "the legend's swatch of {c:?}");
    }
}

#[test]
fn an_open_surface_shows_its_inside_in_red_through_the_hole() {
    let cli = Cli::new();
    // A runs from y 0: without capping it is open at the anterior border.
    let input = write_blocks(&cli, "open.raw", 0, 1);
    let run =
        cli.run(&with(&input, &["--iso", "0.5", "--no-cap", "-o", "open.stl", "--preview", "open.png"]));
    assert_eq!(run.code, 0, "{run}");
    let picture = Picture::read(&cli.path("open.png"));
    let back = |[r, g, _]: [u8; 3]| u16::from(r) > 2 * u16::from(g) + 10;
    let anterior = picture.select(0, back).len();
    let covered = picture.covered(0).len();
    // Looking in through the hole: all of A's front but the marker's front is its inside.
    assert!(anterior * 10 > covered * 6, "{anterior} of {covered} anterior pixels from behind");
    for k in [1, 2] {
        assert!(picture.select(k, back).is_empty(), "view {k} shows a face from behind");
    }
}

/// A gyroid in 80^3 f32 samples, period 8: about 400 000 triangles, enough for several
/// threads' pieces.
fn gyroid(cli: &Cli) -> Vec<&'static str> {
    let n = 80;
    let mut bytes = Vec::with_capacity(n * n * n * 4);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let [a, b, c] = [x, y, z].map(|v| v as f32 * std::f32::consts::TAU / 8.0);
                let v = a.sin() * b.cos() + b.sin() * c.cos() + c.sin() * a.cos();
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(cli.path("gyroid.raw"), bytes).unwrap();
    vec!["gyroid.raw", "--dims", "80,80,80", "--dtype", "f32", "--spacing", "0.3,0.3,0.3", "--iso", "0.2"]
}

#[test]
fn the_picture_is_the_same_bytes_for_any_thread_count() {
    let cli = Cli::new();
    let input = gyroid(&cli);
    let mut pictures = Vec::new();
    for threads in ["1", "2", "3"] {
        let name = format!("g{threads}.png");
        let run = cli.run(&with(
            &input,
            &[
                "-o",
                "g.ply",
                "--preview",
                &name,
                "--preview-size",
                "900x500",
                "--threads",
                threads,
                "--report",
                "r.json",
            ],
        ));
        assert_eq!(run.code, 0, "{run}");
        let r = report(&cli, "r.json");
        assert!(r["mesh"]["triangles"].as_u64().unwrap() > 3 * 65536, "{}", r["mesh"]["triangles"]);
        pictures.push(std::fs::read(cli.path(&name)).unwrap());
    }
    assert!(pictures.iter().all(|p| *p == pictures[0]), "the picture depends on the thread count");
    let picture = Picture::read(&cli.path("g1.png"));
    assert_eq!((picture.width, picture.height), (900, 500));
}

#[test]
fn a_refused_mesh_is_drawn_and_captioned_so() {
    let cli = Cli::new();
    let input = write_blocks(&cli, "tiny.raw", 4, 1);
    // Spacing of 1e-45 mm: the vertices collapse onto subnormal values and the check fails.
    let tiny: Vec<&str> = input.iter().map(|&a| if a == SPACING { "1e-45,1e-45,1e-45" } else { a }).collect();
    let run = cli.run(&with(
        &tiny,
        &["--iso", "0.5", "--strict", "-o", "t.stl", "--preview", "t.png", "--report", "r.json"],
    ));
    assert_eq!(run.code, 3, "{run}");
    assert!(!cli.path("t.stl").exists());
    let r = report(&cli, "r.json");
    assert_eq!(r["status"], "check failed");
    assert_eq!(r["preview"]["path"], "t.png");
    let picture = Picture::read(&cli.path("t.png"));
    assert!(picture.text[2].1.contains("| REFUSED after extraction: "), "{:?}", picture.text);
}

#[test]
fn a_wrong_preview_path_fails_before_any_work_and_a_failed_run_leaves_no_picture() {
    let cli = Cli::new();
    let input = write_blocks(&cli, "b.raw", 4, 1);
    let run = |extra: &[&str]| cli.run(&with(&input, extra));
    let missing = run(&["--iso", "0.5", "-o", "b.stl", "--preview", "nowhere/b.png"]);
    assert_eq!(missing.code, 4, "{missing}");
    assert!(missing.stderr.contains("cannot write the preview picture"), "{missing}");
    let same = run(&["--iso", "0.5", "-o", "same.png", "--format", "stl", "--preview", "same.png"]);
    assert_eq!(same.code, 2, "{same}");
    assert!(same.stderr.contains("the mesh and the preview would both be written to same.png"), "{same}");
    let report = run(&["--iso", "0.5", "-o", "b.stl", "--report", "x.png", "--preview", "x.png"]);
    assert_eq!(report.code, 2, "{report}");
    assert!(report.stderr.contains("the report and the preview"), "{report}");
    let input_png = run(&["--iso", "0.5", "-o", "b.stl", "--preview", "b.raw"]);
    assert_eq!(input_png.code, 2, "{input_png}");
    assert!(input_png.stderr.contains("ends in .png"), "{input_png}");
    for bad in [
        &["--estimate", "--preview", "e.png"][..],
        &["-o", "b.stl", "--preview", "s.png", "--preview-size", "100x50"],
    ] {
        let r = run(&with(&["--iso", "0.5"], bad));
        assert_eq!(r.code, 2, "{r}");
    }
    // No surface: exit 5, and neither the mesh nor the picture.
    let none = run(&["--iso", "7", "-o", "n.stl", "--preview", "n.png"]);
    assert_eq!(none.code, 5, "{none}");
    let files = cli.files();
    assert_eq!(files, ["b.raw"], "left behind: {files:?}");
}

/// The library's front door refuses a picture of an estimate and one that is the input.
#[test]
fn the_library_refuses_a_picture_of_an_estimate_or_over_the_input() {
    use mcube::pipeline::{run, Error, Job, Output, Settings, Silent};
    let cli = Cli::new();
    std::fs::write(cli.path("b.raw"), blocks(4, 1)).unwrap();
    let settings = Settings {
        raw: Some(mcube::io::RawOptions {
            dims: DIMS,
            sample_type: mcube::volume::SampleType::U8,
            endian: mcube::io::Endian::Little,
            spacing_mm: [0.5, 1.0, 2.0],
            header_bytes: 0,
        }),
        ..Settings::at_iso(0.5)
    };
    let job = Job::new(cli.path("b.raw"), Output::Estimate).preview(cli.path("e.png"), (600, 200));
    assert!(matches!(run(&settings, job, &Silent), Err(Error::PreviewOfEstimate)));
    let job =
        Job::new(cli.path("b.raw"), Output::file(cli.path("b.stl"))).preview(cli.path("b.raw"), (600, 200));
    assert!(matches!(run(&settings, job, &Silent), Err(Error::OutputIsInput { .. })));
    assert_eq!(cli.files(), ["b.raw"]);
}
