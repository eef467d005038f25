//! Orthographic z-buffer rasterisation of triangles, flat-shaded with one fixed light
//! (Lambert's cosine law plus an ambient term), into several axis-aligned views of one
//! picture at once.
//!
//! A view is a choice of mesh axis (and sign) for the picture's right, up and toward the
//! viewer; its panel is a rectangle of the picture with a scale (pixels per unit) and the
//! pixel where the mesh origin falls. A triangle covers the pixels whose centres are inside
//! or on its projected edges (edge functions, no fill rule: a pixel on an edge two triangles
//! share takes both fragments, and the depth test picks one). The fragment nearest the
//! viewer wins; at equal depth, the smaller key (part, then triangle index) does. Every
//! fragment's depth and colour come from its own triangle alone, so the picture is the same
//! whatever order the triangles are drawn in and however they are split among threads:
//! the same bytes for any thread count.
//!
//! Shading: the triangle's own normal (no interpolation: at preview sizes a triangle is
//! mostly smaller than a pixel, and a coarse mesh shows its facets, which is honest). A
//! triangle seen from behind (its normal away from the viewer: the inside of a surface
//! through a hole, or a part wound inside out) is drawn in `BACK_FACE`, a dark red, so a
//! defect shows. Not done: perspective, shadows, anti-aliasing, clipping against a near
//! plane (the views are orthographic and see everything), transparency.

use super::Image;
use crate::mesh::Mesh;
use rayon::prelude::*;

/// One axis-aligned orthographic view: the mesh axis (0, 1, 2) and sign that go to the
/// picture's right, up, and toward the viewer. The three must form a right-handed frame
/// (right x up = toward) for the picture not to be a mirror image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Axis and sign to the right.
    pub right: (usize, f32),
    /// Axis and sign up.
    pub up: (usize, f32),
    /// Axis and sign toward the viewer.
    pub toward: (usize, f32),
}

/// A view in its panel: the pixel rectangle `[x0, x1) x [y0, y1)` it draws in, its scale
/// (pixels per mesh unit) and the pixel where the mesh origin's right and up coordinates
/// (0, 0) fall.
#[derive(Clone, Copy, Debug)]
pub struct Panel {
    /// The view.
    pub view: View,
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
    /// Pixels per mesh unit.
    pub scale: f32,
    /// Picture coordinates (column, row; pixel centres at + 0.5) of the mesh origin.
    pub origin: [f32; 2],
}

impl Panel {
    /// `p` in picture coordinates (column, row) and its depth toward the viewer.
    #[inline]
    fn project(&self, p: [f32; 3]) -> [f32; 3] {
        let View { right: (r, rs), up: (u, us), toward: (t, ts) } = self.view;
        [self.origin[0] + rs * p[r] * self.scale, self.origin[1] - us * p[u] * self.scale, ts * p[t]]
    }

    /// A vector's coordinates along right, up and toward.
    #[inline]
    fn rotate(&self, n: [f32; 3]) -> [f32; 3] {
        let View { right: (r, rs), up: (u, us), toward: (t, ts) } = self.view;
        [rs * n[r], us * n[u], ts * n[t]]
    }
}

/// The light's direction in every view (right, up, toward the viewer): from the upper
/// left, in front; (-2, 3, 4) over its length.
const LIGHT: [f32; 3] = [-0.371_390_7, 0.557_086, 0.742_781_4];
/// The share of a colour every lit or unlit face keeps.
const AMBIENT: f32 = 0.3;
/// The share Lambert's law adds for a face turned to the light.
const DIFFUSE: f32 = 0.7;
/// The colour of a triangle seen from behind.
pub const BACK_FACE: [u8; 3] = [150, 30, 40];

/// Depth, key and colour per pixel: the nearest fragment drawn so far.
pub struct Canvas {
    width: usize,
    depth: Vec<f32>,
    key: Vec<u64>,
    colour: Vec<[u8; 3]>,
}

impl Canvas {
    /// An empty canvas of `width` x `height` pixels.
    ///
    /// # Cost
    /// 16 bytes per pixel.
    pub fn new(width: usize, height: usize) -> Canvas {
        let n = width * height;
        Canvas { width, depth: vec![f32::NEG_INFINITY; n], key: vec![u64::MAX; n], colour: vec![[0; 3]; n] }
    }

    /// Keeps the fragment at pixel `i` if it is nearer than the one there, or as near with a
    /// smaller key.
    #[inline]
    fn put(&mut self, i: usize, depth: f32, key: u64, colour: [u8; 3]) {
        let (d, k) = (self.depth[i], self.key[i]);
        if depth > d || (depth == d && key < k) {
            self.depth[i] = depth;
            self.key[i] = key;
            self.colour[i] = colour;
        }
    }

    /// Takes every fragment of `other` (a canvas of the same size) that wins over this
    /// one's.
    pub fn merge(&mut self, other: &Canvas) {
        for i in 0..self.depth.len() {
            if other.key[i] != u64::MAX {
                self.put(i, other.depth[i], other.key[i], other.colour[i]);
            }
        }
    }

    /// Paints every pixel a fragment covered onto `image` (of the canvas's size).
    pub fn paint(&self, image: &mut Image) {
        for (i, (&key, colour)) in self.key.iter().zip(&self.colour).enumerate() {
            if key != u64::MAX {
                image.rgb[3 * i..3 * i + 3].copy_from_slice(colour);
            }
        }
    }

    /// Whether a fragment covers pixel (`x`, `y`).
    pub fn covered(&self, x: usize, y: usize) -> bool {
        self.key[y * self.width + x] != u64::MAX
    }
}

/// `colour` lit by `LIGHT` on a face of unit normal `n` (right, up, toward), or
/// `BACK_FACE` lit on the flipped normal when the face looks away.
#[inline]
fn shade(n: [f32; 3], colour: [u8; 3]) -> [u8; 3] {
    let (n, base) = if n[2] < 0.0 { (n.map(|x| -x), BACK_FACE) } else { (n, colour) };
    let lambert = (n[0] * LIGHT[0] + n[1] * LIGHT[1] + n[2] * LIGHT[2]).max(0.0);
    let f = AMBIENT + DIFFUSE * lambert;
    // Rounded half up (the product is never negative); `as` stops at 255.
    base.map(|c| (f32::from(c) * f + 0.5) as u8)
}

/// The pixels `first..=last` within `start..end` whose centres (`c + 0.5`) lie in `[lo,
/// hi]`: from `ceil(lo - 0.5)` to `floor(hi - 0.5)`; `None` when there are none.
#[inline]
fn span(lo: f32, hi: f32, start: usize, end: usize) -> Option<(usize, usize)> {
    let first = ceil(lo - 0.5).max(start as i64);
    let last = floor(hi - 0.5).min(end as i64 - 1);
    (first <= last).then_some((first as usize, last as usize))
}

/// `v.floor()` as an integer, in a few instructions (`f32::floor` is a call into the maths
/// library on a target without SSE4.1, and this runs several times per triangle). Exact for
/// every finite `v` in `i64`'s range; beyond it, the range's end; NaN gives 0.
#[inline]
fn floor(v: f32) -> i64 {
    let t = v as i64;
    if (t as f32) > v {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `v.ceil()` as an integer, as `floor`.
#[inline]
fn ceil(v: f32) -> i64 {
    let t = v as i64;
    if (t as f32) < v {
        t.saturating_add(1)
    } else {
        t
    }
}

/// Twice the signed area of the triangle (a, b, p) in the picture plane.
#[inline]
fn edge(a: [f32; 3], b: [f32; 3], p: [f32; 2]) -> f32 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Draws triangles `triangles` of `mesh` (indices `first..` in it) into `canvas` in each
/// of `panels`, in `colour`, keyed by `part` and the triangle index. A triangle that
/// refers to a vertex the mesh does not have, or has a position that is not finite, is
/// left out.
pub fn draw(
    canvas: &mut Canvas,
    panels: &[Panel],
    mesh: &Mesh,
    triangles: std::ops::Range<usize>,
    part: u32,
    colour: [u8; 3],
) {
    let positions = &mesh.positions;
    for index in triangles {
        let [a, b, c] = mesh.triangles[index];
        let (Some(&p0), Some(&p1), Some(&p2)) =
            (positions.get(a as usize), positions.get(b as usize), positions.get(c as usize))
        else {
            continue;
        };
        let (e1, e2) = ([0, 1, 2].map(|k| p1[k] - p0[k]), [0, 1, 2].map(|k| p2[k] - p0[k]));
        let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if !(length > 0.0 && length.is_finite()) {
            continue;
        }
        let n = n.map(|x| x / length);
        let key = (u64::from(part) << 32) | index as u64;
        for panel in panels {
            let (q0, q1, q2) = (panel.project(p0), panel.project(p1), panel.project(p2));
            let area = edge(q0, q1, [q2[0], q2[1]]);
            if area == 0.0 || !area.is_finite() {
                continue;
            }
            let (xmin, xmax) = (q0[0].min(q1[0]).min(q2[0]), q0[0].max(q1[0]).max(q2[0]));
            let (ymin, ymax) = (q0[1].min(q1[1]).min(q2[1]), q0[1].max(q1[1]).max(q2[1]));
            let Some((x_first, x_last)) = span(xmin, xmax, panel.x0, panel.x1) else { continue };
            let Some((y_first, y_last)) = span(ymin, ymax, panel.y0, panel.y1) else { continue };
            let rgb = shade(panel.rotate(n), colour);
            let sign = area.signum();
            let inverse = 1.0 / area;
            for y in y_first..=y_last {
                let py = y as f32 + 0.5;
                for x in x_first..=x_last {
                    let p = [x as f32 + 0.5, py];
                    let (w0, w1, w2) = (edge(q1, q2, p), edge(q2, q0, p), edge(q0, q1, p));
                    if sign * w0 >= 0.0 && sign * w1 >= 0.0 && sign * w2 >= 0.0 {
                        let depth = (w0 * q0[2] + w1 * q1[2] + w2 * q2[2]) * inverse;
                        canvas.put(y * canvas.width + x, depth, key, rgb);
                    }
                }
            }
        }
    }
}

/// Triangles per piece of work when a mesh is drawn by several threads.
const PIECE: usize = 1 << 16;
/// At most this many canvases in flight (each takes 16 bytes per pixel).
const MAX_PIECES: usize = 8;

/// `draw` of the whole of `mesh` on the threads of the current pool: the triangles split
/// into a piece per thread (at most `MAX_PIECES`), each drawn on its own canvas and merged
/// into `canvas`. The same pixels as drawing them in one go.
///
/// # Cost
/// One canvas per piece beyond the first; O(triangles + covered pixels) work.
pub fn draw_parallel(canvas: &mut Canvas, panels: &[Panel], mesh: &Mesh, part: u32, colour: [u8; 3]) {
    let n = mesh.triangles.len();
    let pieces = rayon::current_num_threads().clamp(1, MAX_PIECES).min(n.div_ceil(PIECE)).max(1);
    if pieces == 1 {
        draw(canvas, panels, mesh, 0..n, part, colour);
        return;
    }
    let size = n.div_ceil(pieces);
    let height = canvas.depth.len() / canvas.width.max(1);
    let width = canvas.width;
    // The first piece goes straight onto `canvas`, beside the others (not after them).
    let ((), drawn) = rayon::join(
        || draw(canvas, panels, mesh, 0..size.min(n), part, colour),
        || {
            (1..pieces)
                .into_par_iter()
                .map(|k| {
                    let mut own = Canvas::new(width, height);
                    draw(&mut own, panels, mesh, k * size..((k + 1) * size).min(n), part, colour);
                    own
                })
                .collect::<Vec<Canvas>>()
        },
    );
    for own in &drawn {
        canvas.merge(own);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRONT: View = View { right: (0, 1.0), up: (2, 1.0), toward: (1, -1.0) };

    fn panel(size: usize) -> Panel {
        Panel { view: FRONT, x0: 0, y0: 0, x1: size, y1: size, scale: 1.0, origin: [0.0, size as f32] }
    }

    /// A square in the x-z plane, both triangles facing -y (toward the viewer).
    fn square(lo: f32, hi: f32, y: f32) -> Mesh {
        Mesh {
            positions: vec![[lo, y, lo], [hi, y, lo], [hi, y, hi], [lo, y, hi]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn floor_and_ceil_agree_with_the_maths_library() {
        let mut values = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e-30, -1e-30, 16_777_215.0];
        values.extend([16_777_216.0, -16_777_217.0, 1e12, -1e12, 0.999_999_94, -0.999_999_94]);
        values.extend((0..20_000).map(|i| (i as f32 - 10_000.0) * 0.037));
        values.extend([f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 4e18, -4e18]);
        for v in values {
            assert_eq!(floor(v), v.floor() as i64, "floor {v}");
            assert_eq!(ceil(v), v.ceil() as i64, "ceil {v}");
        }
        // Beyond i64 the ends (where the callers clamp anyway), and NaN gives 0.
        assert_eq!((floor(1e30), floor(-1e30), ceil(f32::INFINITY)), (i64::MAX, i64::MIN, i64::MAX));
        assert_eq!((floor(f32::NAN), ceil(f32::NAN)), (0, 0));
        // Centres 2.5 and 3.5 lie in [2.5, 3.6]; none in [2.6, 3.4]; the panel clips.
        assert_eq!(span(2.5, 3.6, 0, 10), Some((2, 3)));
        assert_eq!(span(2.6, 3.4, 0, 10), None);
        assert_eq!(span(-5.0, 50.0, 1, 10), Some((1, 9)));
        assert_eq!(span(-5.0, -1.0, 0, 10), None);
    }

    #[test]
    fn the_light_is_a_unit_vector() {
        let length = LIGHT.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((length - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_square_covers_the_pixels_whose_centres_it_holds() {
        let mut canvas = Canvas::new(20, 20);
        draw(&mut canvas, &[panel(20)], &square(2.0, 10.0, 0.0), 0..2, 0, [200; 3]);
        // Columns 2..=9 and rows 20 - 10 = 10 ..= 17 (z from 2 to 10 upward).
        for y in 0..20 {
            for x in 0..20 {
                assert_eq!(canvas.covered(x, y), (2..10).contains(&x) && (10..18).contains(&y), "{x} {y}");
            }
        }
        // Facing the viewer: its own colour, not the back face's.
        assert_eq!(canvas.colour[12 * 20 + 5], shade([0.0, 0.0, 1.0], [200; 3]));
    }

    #[test]
    fn the_nearer_square_wins_and_a_face_seen_from_behind_is_back_face_red() {
        let mut canvas = Canvas::new(20, 20);
        let near = square(0.0, 8.0, -5.0);
        let mut far = square(4.0, 12.0, 5.0);
        far.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        draw(&mut canvas, &[panel(20)], &far, 0..2, 1, [50; 3]);
        draw(&mut canvas, &[panel(20)], &near, 0..2, 0, [200; 3]);
        let at = |x: usize, y: usize| canvas.colour[y * 20 + x];
        assert_eq!(at(5, 15), shade([0.0, 0.0, 1.0], [200; 3]), "the near square in front");
        assert_eq!(at(10, 10), shade([0.0, 0.0, 1.0], BACK_FACE), "the far square, wound away");
    }

    #[test]
    fn the_order_and_the_split_of_the_triangles_do_not_change_a_pixel() {
        // Overlapping squares at equal depth: the key decides, whatever the order.
        let mut mesh = square(0.0, 10.0, 0.0);
        let other = square(5.0, 15.0, 0.0);
        mesh.positions.extend(other.positions);
        mesh.triangles.extend(other.triangles.iter().map(|t| t.map(|i| i + 4)));
        let mut forward = Canvas::new(20, 20);
        draw(&mut forward, &[panel(20)], &mesh, 0..4, 0, [120; 3]);
        let mut backward = Canvas::new(20, 20);
        for k in (0..4).rev() {
            draw(&mut backward, &[panel(20)], &mesh, k..k + 1, 0, [120; 3]);
        }
        assert_eq!(forward.key, backward.key);
        assert_eq!(forward.colour, backward.colour);
    }

    #[test]
    fn triangles_off_the_panel_or_broken_draw_nothing() {
        let mut canvas = Canvas::new(10, 10);
        let mut mesh = square(30.0, 40.0, 0.0);
        mesh.positions.push([f32::NAN, 0.0, 0.0]);
        mesh.triangles.push([0, 1, 4]);
        mesh.triangles.push([0, 1, 99]);
        draw(&mut canvas, &[panel(10)], &mesh, 0..4, 0, [1; 3]);
        assert!(canvas.key.iter().all(|&k| k == u64::MAX));
    }
}
