//! A ZIP archive written front to back, for the packages of formats built on one (3MF's
//! Open Packaging Conventions): each entry streamed through deflate (or stored) with its
//! size and CRC-32 in a data descriptor after it (general purpose flag bit 3), so nothing is
//! held or sought back to; then the central directory. Sizes and offsets past 4 GiB go in
//! the ZIP64 extra field and end records (PKWARE's APPNOTE.TXT 6.3, sections 4.3 to 4.5).
//!
//! Deflate runs in parallel: the entry is cut into blocks of `BLOCK` bytes, each deflated
//! on its own (no dictionary from the one before) and ended by a sync flush (an empty stored
//! block, byte-aligned), the last by the final block; the pieces joined in order are one
//! deflate stream (RFC 1951, 3.2.3 to 3.2.4), as pigz's independent mode makes. The blocks
//! are cut at fixed offsets, so the bytes do not depend on the thread count.
//!
//! The bytes depend on the entries alone: every entry is dated 1980-01-01 00:00 (the
//! format's first day), so a mesh written twice is the same file. Not done: reading,
//! encryption, comments, entries spanning disks.

use std::io::Write;

/// An entry's compression: deflate at a level (0 to 9), or stored as it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Method {
    Stored,
    Deflated(u32),
}

/// What the central directory says of an entry.
struct Entry {
    name: String,
    method: Method,
    crc: u32,
    compressed: u64,
    size: u64,
    offset: u64,
}

/// An archive being written to `out`.
pub(super) struct ZipWriter<'a> {
    out: &'a mut dyn Write,
    /// Bytes written so far.
    at: u64,
    entries: Vec<Entry>,
}

/// Counts what passes through it into `out`.
struct Counting<'a> {
    out: &'a mut dyn Write,
    bytes: u64,
}

impl Write for Counting<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Sums the CRC-32 and the length of what passes through it into `out`.
struct Summing<W: Write> {
    out: W,
    crc: flate2::Crc,
    /// Bytes (`Crc::amount` wraps at 4 GiB).
    bytes: u64,
}

impl<W: Write> Write for Summing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.crc.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Bytes of an entry deflated as one piece.
const BLOCK: usize = 1 << 20;

/// Deflates what is written to it in `BLOCK`-byte pieces, several at once on the pool,
/// into `out` in order (see the module comment).
struct BlockDeflate<W: Write> {
    out: W,
    level: u32,
    /// Full blocks not yet deflated, then the one being filled.
    blocks: Vec<Vec<u8>>,
    /// Full blocks deflated together.
    batch: usize,
    /// Memory of blocks already deflated, for the next ones.
    spare: Vec<Vec<u8>>,
}

impl<W: Write> BlockDeflate<W> {
    fn new(out: W, level: u32) -> BlockDeflate<W> {
        let batch = 2 * rayon::current_num_threads().max(1);
        BlockDeflate { out, level, blocks: vec![Vec::new()], batch, spare: Vec::new() }
    }

    /// Deflates the blocks before the one being filled (with `last`, that one too, ending
    /// the stream) and writes them in order.
    fn drain(&mut self, last: bool) -> std::io::Result<()> {
        use rayon::prelude::*;
        let keep = usize::from(!last);
        let ready = self.blocks.len() - keep;
        let level = self.level;
        let pieces: Vec<std::io::Result<Vec<u8>>> = self.blocks[..ready]
            .par_iter()
            .enumerate()
            .map(|(k, block)| deflate_piece(block, level, last && k + 1 == ready))
            .collect();
        for piece in pieces {
            self.out.write_all(&piece?)?;
        }
        for mut block in self.blocks.drain(..ready) {
            block.clear();
            self.spare.push(block);
        }
        Ok(())
    }

    /// Ends the stream (an empty entry is the final block alone).
    fn finish(mut self) -> std::io::Result<W> {
        self.drain(true)?;
        Ok(self.out)
    }
}

impl<W: Write> Write for BlockDeflate<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let filling = self.blocks.last_mut().expect("a block is being filled");
        if filling.capacity() == 0 {
            *filling = self.spare.pop().unwrap_or_else(|| Vec::with_capacity(BLOCK));
        }
        let n = buf.len().min(BLOCK - filling.len());
        filling.extend_from_slice(&buf[..n]);
        if filling.len() == BLOCK {
            self.blocks.push(Vec::new());
            if self.blocks.len() > self.batch {
                self.drain(false)?;
            }
        }
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// `block` deflated on its own at `level`, ended by a sync flush, or with `last` by the
/// final block.
fn deflate_piece(block: &[u8], level: u32, last: bool) -> std::io::Result<Vec<u8>> {
    use flate2::{Compress, Compression, FlushCompress, Status};
    let mut deflate = Compress::new(Compression::new(level), false);
    let mut out = Vec::with_capacity(block.len() / 2 + 64);
    let flush = if last { FlushCompress::Finish } else { FlushCompress::Sync };
    loop {
        if out.len() == out.capacity() {
            out.reserve(out.capacity().max(4096));
        }
        let done = deflate.total_in() as usize;
        let status = deflate.compress_vec(&block[done..], &mut out, flush).map_err(std::io::Error::other)?;
        let consumed = deflate.total_in() as usize == block.len();
        // A sync flush is complete once all input is in and output room is left over.
        match status {
            Status::StreamEnd => break,
            _ if consumed && !last && out.len() < out.capacity() => break,
            _ => {}
        }
    }
    Ok(out)
}

/// MS-DOS time and date of 1980-01-01 00:00.
const DOS_TIME: u16 = 0;
const DOS_DATE: u16 = (1 << 5) | 1;
/// Flag bit 3: sizes and CRC follow the data.
const DESCRIPTOR_FLAG: u16 = 1 << 3;
const FITS: u64 = 0xFFFF_FFFF;

fn method_code(method: Method) -> u16 {
    match method {
        Method::Stored => 0,
        Method::Deflated(_) => 8,
    }
}

impl<'a> ZipWriter<'a> {
    /// An empty archive at the start of `out`.
    pub(super) fn new(out: &'a mut dyn Write) -> ZipWriter<'a> {
        ZipWriter { out, at: 0, entries: Vec::new() }
    }

    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.out.write_all(bytes)?;
        self.at += bytes.len() as u64;
        Ok(())
    }

    /// Adds entry `name` (a path with `/` separators, ASCII) with what `body` writes,
    /// compressed by `method`.
    ///
    /// # Errors
    /// What `out` or `body` returns.
    pub(super) fn entry(
        &mut self,
        name: &str,
        method: Method,
        body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        debug_assert!(name.is_ascii());
        let offset = self.at;
        let mut head = Vec::with_capacity(30 + name.len());
        head.extend(0x0403_4b50u32.to_le_bytes());
        head.extend(20u16.to_le_bytes());
        head.extend(DESCRIPTOR_FLAG.to_le_bytes());
        head.extend(method_code(method).to_le_bytes());
        head.extend(DOS_TIME.to_le_bytes());
        head.extend(DOS_DATE.to_le_bytes());
        // CRC and sizes: in the descriptor.
        head.extend([0u8; 12]);
        head.extend((name.len() as u16).to_le_bytes());
        head.extend(0u16.to_le_bytes());
        head.extend(name.as_bytes());
        self.put(&head)?;
        let mut counting = Counting { out: &mut *self.out, bytes: 0 };
        let (crc, size) = match method {
            Method::Stored => {
                let mut summing = Summing { out: &mut counting, crc: flate2::Crc::new(), bytes: 0 };
                body(&mut summing)?;
                (summing.crc.sum(), summing.bytes)
            }
            Method::Deflated(level) => {
                let encoder = BlockDeflate::new(&mut counting, level);
                let mut summing = Summing { out: encoder, crc: flate2::Crc::new(), bytes: 0 };
                body(&mut summing)?;
                let (crc, size) = (summing.crc.sum(), summing.bytes);
                summing.out.finish()?;
                (crc, size)
            }
        };
        let compressed = counting.bytes;
        self.at += compressed;
        let mut descriptor = Vec::with_capacity(24);
        descriptor.extend(0x0807_4b50u32.to_le_bytes());
        descriptor.extend(crc.to_le_bytes());
        if compressed > FITS || size > FITS {
            descriptor.extend(compressed.to_le_bytes());
            descriptor.extend(size.to_le_bytes());
        } else {
            descriptor.extend((compressed as u32).to_le_bytes());
            descriptor.extend((size as u32).to_le_bytes());
        }
        self.put(&descriptor)?;
        self.entries.push(Entry { name: name.to_string(), method, crc, compressed, size, offset });
        Ok(())
    }

    /// Writes the central directory and the end records, and flushes.
    ///
    /// # Errors
    /// What `out` returns.
    pub(super) fn finish(mut self) -> std::io::Result<()> {
        let start = self.at;
        let entries = std::mem::take(&mut self.entries);
        for e in &entries {
            // Values past 32 bits go in the ZIP64 extra field, in this order.
            let mut extra = Vec::new();
            for (value, over) in
                [(e.size, e.size > FITS), (e.compressed, e.compressed > FITS), (e.offset, e.offset > FITS)]
            {
                if over {
                    extra.extend(value.to_le_bytes());
                }
            }
            let version: u16 = if extra.is_empty() { 20 } else { 45 };
            let narrow = |v: u64| if v > FITS { u32::MAX } else { v as u32 };
            let mut record = Vec::with_capacity(46 + e.name.len() + extra.len() + 4);
            record.extend(0x0201_4b50u32.to_le_bytes());
            record.extend(version.to_le_bytes());
            record.extend(version.to_le_bytes());
            record.extend(DESCRIPTOR_FLAG.to_le_bytes());
            record.extend(method_code(e.method).to_le_bytes());
            record.extend(DOS_TIME.to_le_bytes());
            record.extend(DOS_DATE.to_le_bytes());
            record.extend(e.crc.to_le_bytes());
            record.extend(narrow(e.compressed).to_le_bytes());
            record.extend(narrow(e.size).to_le_bytes());
            record.extend((e.name.len() as u16).to_le_bytes());
            let extra_len = if extra.is_empty() { 0 } else { extra.len() + 4 };
            record.extend((extra_len as u16).to_le_bytes());
            // Comment length, disk, internal and external attributes.
            record.extend([0u8; 2 + 2 + 2 + 4]);
            record.extend(narrow(e.offset).to_le_bytes());
            record.extend(e.name.as_bytes());
            if !extra.is_empty() {
                record.extend(1u16.to_le_bytes());
                record.extend((extra.len() as u16).to_le_bytes());
                record.extend(extra);
            }
            self.put(&record)?;
        }
        let (count, size) = (entries.len() as u64, self.at - start);
        if start > FITS || size > FITS || count > 0xFFFF {
            let record_at = self.at;
            let mut end64 = Vec::with_capacity(56 + 20);
            end64.extend(0x0606_4b50u32.to_le_bytes());
            end64.extend(44u64.to_le_bytes());
            end64.extend(45u16.to_le_bytes());
            end64.extend(45u16.to_le_bytes());
            end64.extend([0u8; 8]);
            end64.extend(count.to_le_bytes());
            end64.extend(count.to_le_bytes());
            end64.extend(size.to_le_bytes());
            end64.extend(start.to_le_bytes());
            // The locator.
            end64.extend(0x0706_4b50u32.to_le_bytes());
            end64.extend(0u32.to_le_bytes());
            end64.extend(record_at.to_le_bytes());
            end64.extend(1u32.to_le_bytes());
            self.put(&end64)?;
        }
        let mut end = Vec::with_capacity(22);
        end.extend(0x0605_4b50u32.to_le_bytes());
        end.extend([0u8; 4]);
        let short = count.min(0xFFFF) as u16;
        end.extend(short.to_le_bytes());
        end.extend(short.to_le_bytes());
        end.extend((size.min(FITS) as u32).to_le_bytes());
        end.extend((start.min(FITS) as u32).to_le_bytes());
        end.extend(0u16.to_le_bytes());
        self.put(&end)?;
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_archive_has_its_entries_sizes_and_checksums_where_the_format_puts_them() {
        let mut bytes = Vec::new();
        let mut zip = ZipWriter::new(&mut bytes);
        zip.entry("a.txt", Method::Stored, |out| out.write_all(b"hello")).unwrap();
        let long = vec![b'x'; 10_000];
        zip.entry("dir/b.txt", Method::Deflated(6), |out| out.write_all(&long)).unwrap();
        zip.finish().unwrap();
        let u16_at = |k: usize| u16::from_le_bytes([bytes[k], bytes[k + 1]]);
        let u32_at = |k: usize| u32::from_le_bytes(bytes[k..k + 4].try_into().unwrap());
        // The end record: two entries, and the directory where it says.
        let end = bytes.len() - 22;
        assert_eq!(u32_at(end), 0x0605_4b50);
        assert_eq!((u16_at(end + 8), u16_at(end + 10)), (2, 2));
        let directory = u32_at(end + 16) as usize;
        assert_eq!(directory + u32_at(end + 12) as usize, end);
        // The first entry stored: its data after its header, its CRC-32 the known one.
        assert_eq!(u32_at(directory), 0x0201_4b50);
        assert_eq!(u32_at(directory + 16), 0x3610_a686, "CRC-32 of \"hello\"");
        assert_eq!((u32_at(directory + 20), u32_at(directory + 24)), (5, 5));
        assert_eq!(&bytes[30 + 5..30 + 10], b"hello");
        // The second deflated: it inflates back to what was written.
        let second = directory + 46 + 5;
        assert_eq!(u32_at(second), 0x0201_4b50);
        let (compressed, size, offset) =
            (u32_at(second + 20) as usize, u32_at(second + 24) as usize, u32_at(second + 42) as usize);
        assert_eq!(size, long.len());
        assert!(compressed < 200, "{compressed}");
        let data = offset + 30 + "dir/b.txt".len();
        let mut inflated = Vec::new();
        std::io::Read::read_to_end(
            &mut flate2::read::DeflateDecoder::new(&bytes[data..data + compressed]),
            &mut inflated,
        )
        .unwrap();
        assert_eq!(inflated, long);
        // Its descriptor follows its data.
        assert_eq!(u32_at(data + compressed), 0x0807_4b50);
        assert_eq!(u32_at(data + compressed + 4), u32_at(second + 16));
    }

    /// The one deflated entry of an archive of `body`, written on a pool of `threads`.
    fn deflated(body: &[u8], threads: usize) -> Vec<u8> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut bytes = Vec::new();
        pool.install(|| {
            let mut zip = ZipWriter::new(&mut bytes);
            // In odd pieces, so blocks fill across writes.
            zip.entry("m", Method::Deflated(1), |out| body.chunks(77_777).try_for_each(|c| out.write_all(c)))
                .unwrap();
            zip.finish().unwrap();
        });
        bytes
    }

    #[test]
    fn an_entry_deflated_in_blocks_in_parallel_is_one_stream_whatever_the_threads() {
        // 3.5 blocks of text that compresses, and an entry of exactly two blocks, and none.
        let text: Vec<u8> =
            (0..(BLOCK * 7 / 2)).map(|i| b"0123456789 <vertex x=\"\"/>\n"[(i * 7 + i / 1000) % 26]).collect();
        for body in [&text[..], &text[..2 * BLOCK], &[]] {
            let one = deflated(body, 1);
            assert_eq!(deflated(body, 4), one, "the bytes depend on the threads");
            let compressed = u32::from_le_bytes(one[18..22].try_into().unwrap());
            assert_eq!(compressed, 0, "sizes are in the descriptor");
            let data = &one[30 + 1..];
            let mut inflated = Vec::new();
            let mut decoder = flate2::read::DeflateDecoder::new(data);
            std::io::Read::read_to_end(&mut decoder, &mut inflated).unwrap();
            assert!(inflated == body, "{} bytes back of {}", inflated.len(), body.len());
            // The stream ends where the descriptor begins.
            let used = decoder.total_in() as usize;
            assert_eq!(&data[used..used + 4], &0x0807_4b50u32.to_le_bytes());
        }
    }
}
