//! What the text writers share: numbers in their shortest exact form, lines formatted in
//! parallel blocks and written in order, and the sampling their size estimates use.
//!
//! Values are the shortest decimal that reads back to the same f32 (Ryu, Adams 2018).
//! An estimate counts what it can exactly (headers, index digits) and measures the rest
//! on up to 4096 evenly spaced items formatted exactly as the writer formats them, scaled
//! to the full count.

use std::io::Write;

/// A value for a message: up to four decimals without trailing zeros ("300", "0.5"), and
/// in exponent form when that would be long or lose it all ("1e308", "2.5e-7").
pub(crate) fn short_number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
        return format!("{v:e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Appends `values` to `text`, separated by single spaces, each in the shortest decimal
/// form that reads back to the same f32 ("3.0", "-0.1", "1e-7").
#[inline]
pub(super) fn push_floats(text: &mut Vec<u8>, values: &[f32]) {
    let mut buffer = ryu::Buffer::new();
    for (k, v) in values.iter().enumerate() {
        if k > 0 {
            text.push(b' ');
        }
        text.extend_from_slice(buffer.format(*v).as_bytes());
    }
}

/// Formats `items` in parallel blocks of `block` items with `format(first index, block,
/// text)` and writes the blocks in order. Two sets of text buffers (a few blocks per thread
/// each) alternate: one window is written while the next is formatted, and the buffers are
/// reused, so memory stays flat.
pub(super) fn write_blocks<T: Sync>(
    items: &[T],
    block: usize,
    out: &mut dyn Write,
    format: impl Fn(usize, &[T], &mut Vec<u8>) + Sync,
) -> std::io::Result<()> {
    use rayon::prelude::*;
    let per_window = 2 * rayon::current_num_threads().max(1);
    let window = block * per_window;
    let fill = |buffers: &mut Vec<Vec<u8>>, g: usize| {
        let group = &items[(g * window).min(items.len())..((g + 1) * window).min(items.len())];
        buffers.par_iter_mut().enumerate().for_each(|(c, text)| {
            text.clear();
            if let Some(chunk) = group.chunks(block).nth(c) {
                format(g * window + c * block, chunk, text);
            }
        });
    };
    let windows = items.len().div_ceil(window);
    let (mut ready, mut next): (Vec<Vec<u8>>, Vec<Vec<u8>>) =
        (vec![Vec::new(); per_window], vec![Vec::new(); per_window]);
    if windows > 0 {
        fill(&mut ready, 0);
    }
    for g in 0..windows {
        let mut written = Ok(());
        // The writer stays on this thread (the stream need not be Send); the pool formats.
        rayon::in_place_scope(|scope| {
            if g + 1 < windows {
                let next = &mut next;
                let fill = &fill;
                scope.spawn(move |_| fill(next, g + 1));
            }
            written = ready.iter().try_for_each(|text| out.write_all(text));
        });
        written?;
        std::mem::swap(&mut ready, &mut next);
    }
    Ok(())
}

/// Items an estimate formats at most.
const SAMPLE: usize = 4096;

/// The decimal digits of `n`.
pub(super) fn digits(mut n: u64) -> u64 {
    let mut d = 1;
    while n >= 10 {
        n /= 10;
        d += 1;
    }
    d
}

/// The total digits of every index of `triangles`, each plus `base` (1 for OBJ's 1-based
/// indices).
pub(super) fn index_digits(triangles: &[[u32; 3]], base: u64) -> u64 {
    triangles.iter().map(|t| t.iter().map(|&i| digits(u64::from(i) + base)).sum::<u64>()).sum()
}

/// The mean bytes of `line(i)` over up to `SAMPLE` evenly spaced i in 0..n, times n.
pub(super) fn scaled(n: usize, mut line: impl FnMut(usize, &mut Vec<u8>)) -> u64 {
    if n == 0 {
        return 0;
    }
    let step = n.div_ceil(SAMPLE).max(1);
    let (mut bytes, mut count, mut text) = (0u64, 0u64, Vec::new());
    for i in (0..n).step_by(step) {
        text.clear();
        line(i, &mut text);
        bytes += text.len() as u64;
        count += 1;
    }
    (bytes as f64 / count as f64 * n as f64).round() as u64
}

#[cfg(test)]
mod tests {
    #[test]
    fn values_print_short() {
        let s = super::short_number;
        assert_eq!(
            [s(300.0), s(-0.5), s(1e308), s(2.5e-7), s(0.0), s(1e14)],
            ["300", "-0.5", "1e308", "2.5e-7", "0", "100000000000000"]
        );
    }

    #[test]
    fn digits_count() {
        assert_eq!([0, 9, 10, 99, 100, 4294967295].map(super::digits), [1, 1, 2, 2, 3, 10]);
        assert_eq!(super::index_digits(&[[0, 9, 99]], 1), 1 + 2 + 3);
    }

    #[test]
    fn shortest_floats() {
        let mut text = Vec::new();
        super::push_floats(&mut text, &[3.0, -0.1, 1e-7]);
        assert_eq!(text, b"3.0 -0.1 1e-7");
    }
}
