//! A streamed mesh kept on disk for the passes that read it again (component selection of
//! a mesh that is never whole): each chunk as the extraction made it (its first vertex id,
//! its first new vertex id, its new vertices and its triangles) written in order to one
//! temporary file beside the output (`.NAME.mesh.mcube-PID.part`, removed when dropped,
//! on failure and by the signal handler), and given back chunk by chunk, as often as
//! asked. The values are in the machine's byte order: the file never outlives the run. It
//! takes 12 bytes per vertex and 12 per triangle of disk, and two chunks of memory while
//! it is read. Chunks can be kept with their new vertices' normals (12 bytes more per
//! vertex). `PartSpill` keeps the meshes of many parts (labels) in one such file.

use super::temp::Spill;
use super::WriteError;
use crate::mesh::Chunk;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The chunks written so far.
pub struct MeshSpill {
    spill: Spill,
    /// The output it is kept for (for messages).
    target: PathBuf,
    chunks: usize,
    /// Whether the chunks were pushed with normals.
    normals: bool,
}

impl MeshSpill {
    /// An empty spill beside `target`.
    ///
    /// # Errors
    /// `CreateFile` when the file cannot be made.
    pub fn beside(target: &Path) -> Result<MeshSpill, WriteError> {
        MeshSpill::named(target, "mesh")
    }

    /// A second spill beside `target` (`.NAME.final.mcube-PID.part`), beside one that
    /// `beside` made: for the final mesh of a run whose passes read the first.
    ///
    /// # Errors
    /// As `beside`.
    pub fn beside_final(target: &Path) -> Result<MeshSpill, WriteError> {
        MeshSpill::named(target, "final")
    }

    fn named(target: &Path, tag: &str) -> Result<MeshSpill, WriteError> {
        let spill = Spill::beside(target, tag).map_err(|source| WriteError::CreateFile {
            path: target.to_path_buf(),
            dir: target.parent().map_or_else(PathBuf::new, Path::to_path_buf),
            source,
        })?;
        Ok(MeshSpill { spill, target: target.to_path_buf(), chunks: 0, normals: false })
    }

    fn error(&self, source: std::io::Error) -> WriteError {
        WriteError::WriteFile { path: self.target.clone(), source }
    }

    /// Appends `chunk`.
    ///
    /// # Errors
    /// `WriteFile` when the disk refuses it.
    ///
    /// # Panics
    /// When the chunks before were pushed with normals.
    pub fn push(&mut self, chunk: Chunk<'_>) -> Result<(), WriteError> {
        assert!(!self.normals || self.chunks == 0, "the chunks of a spill all have normals or none");
        write_chunk(self.spill.writer(), chunk).map_err(|e| self.error(e))?;
        self.chunks += 1;
        Ok(())
    }

    /// Appends `chunk` with `normals`, those of its new vertices.
    ///
    /// # Errors
    /// As `push`.
    ///
    /// # Panics
    /// When the chunks before were pushed without normals, or `normals` are not as many as
    /// the new vertices.
    pub fn push_with_normals(&mut self, chunk: Chunk<'_>, normals: &[[f32; 3]]) -> Result<(), WriteError> {
        assert!(self.normals || self.chunks == 0, "the chunks of a spill all have normals or none");
        assert_eq!(normals.len(), chunk.new_positions().len(), "a normal per new vertex");
        self.normals = true;
        let out = self.spill.writer();
        let written = write_chunk(out, chunk).and_then(|_| out.write_all(bytemuck::cast_slice(normals)));
        written.map_err(|e| self.error(e))?;
        self.chunks += 1;
        Ok(())
    }

    /// Whether the chunks were pushed with normals.
    pub fn has_normals(&self) -> bool {
        self.normals
    }

    /// Gives every chunk pushed, in order, to `each`.
    ///
    /// # Errors
    /// `WriteFile` (as `E`) when the file cannot be read back; what `each` returns.
    pub fn replay<E: From<WriteError>>(
        &mut self,
        mut each: impl FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        self.replay_with_normals(|chunk, _| each(chunk))
    }

    /// `replay`, with the normals of each chunk's new vertices when they were pushed with
    /// them.
    ///
    /// # Errors
    /// As `replay`.
    pub fn replay_with_normals<E: From<WriteError>>(
        &mut self,
        mut each: impl FnMut(Chunk<'_>, Option<&[[f32; 3]]>) -> Result<(), E>,
    ) -> Result<(), E> {
        let file = self.spill.reread().map_err(|e| self.error(e))?;
        let mut input = std::io::BufReader::with_capacity(super::WRITE_BUFFER_BYTES, file);
        let mut rebuilt = Rebuilt::default();
        let mut normals = Vec::new();
        for _ in 0..self.chunks {
            let chunk = rebuilt.next(&mut input).map_err(|e| self.error(e))?;
            if self.normals {
                normals.resize(chunk.new_positions().len(), [0.0; 3]);
                input.read_exact(bytemuck::cast_slice_mut(&mut normals)).map_err(|e| self.error(e))?;
            }
            each(chunk, self.normals.then_some(&normals[..]))?;
        }
        Ok(())
    }
}

/// One chunk as it goes to the file: its head (first id, first new id, new vertices,
/// triangles), its new vertices and its triangles.
fn write_chunk(out: &mut dyn Write, chunk: Chunk<'_>) -> std::io::Result<u64> {
    let fresh = chunk.new_positions();
    let head = [chunk.base, chunk.new_from, fresh.len() as u32, chunk.triangles.len() as u32];
    out.write_all(bytemuck::cast_slice(&head))?;
    out.write_all(bytemuck::cast_slice(fresh))?;
    out.write_all(bytemuck::cast_slice(chunk.triangles))?;
    Ok(16 + 12 * (fresh.len() + chunk.triangles.len()) as u64)
}

/// The chunks of one mesh read back in order: the vertices from the current chunk's first
/// id on, and its triangles.
#[derive(Default)]
struct Rebuilt {
    positions: Vec<[f32; 3]>,
    base: u32,
    triangles: Vec<[u32; 3]>,
}

impl Rebuilt {
    /// The next chunk, from `input`.
    fn next(&mut self, input: &mut dyn Read) -> std::io::Result<Chunk<'_>> {
        let mut head = [0u32; 4];
        input.read_exact(bytemuck::cast_slice_mut(&mut head))?;
        let [first, new_from, fresh, count] = head;
        let kept = new_from.checked_sub(first).zip(first.checked_sub(self.base));
        let (Some((old, drop)), true) =
            (kept, (self.base as usize + self.positions.len()) == new_from as usize)
        else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "the mesh spill is out of order",
            ));
        };
        debug_assert_eq!(old as usize + drop as usize, self.positions.len());
        self.positions.drain(..drop as usize);
        self.base = first;
        let at = self.positions.len();
        self.positions.resize(at + fresh as usize, [0.0; 3]);
        input.read_exact(bytemuck::cast_slice_mut(&mut self.positions[at..]))?;
        self.triangles.resize(count as usize, [0; 3]);
        input.read_exact(bytemuck::cast_slice_mut(&mut self.triangles))?;
        Ok(Chunk { base: self.base, positions: &self.positions, new_from, triangles: &self.triangles })
    }
}

/// The streamed meshes of many parts (the labels of a label map) kept on disk in one
/// temporary file beside the output: chunks of any part pushed in any interleaving, each
/// part's in its order, and each part's chunks given back in that order, parts read back
/// at once from several threads. One file whatever the number of parts (a file per part
/// would need a descriptor per label), and an index of 16 bytes per chunk in memory.
pub struct PartSpill {
    spill: Spill,
    target: PathBuf,
    /// Per part, the offset and length of each of its chunks.
    index: Vec<Vec<(u64, u64)>>,
    /// Per part, its vertices and triangles.
    counts: Vec<(usize, usize)>,
    written: u64,
    /// The file read back, once writing is over.
    reading: Option<std::sync::Mutex<std::fs::File>>,
}

impl PartSpill {
    /// An empty spill for `parts` parts beside `target`.
    ///
    /// # Errors
    /// `CreateFile` when the file cannot be made.
    pub fn beside(target: &Path, parts: usize) -> Result<PartSpill, WriteError> {
        let spill = Spill::beside(target, "mesh").map_err(|source| WriteError::CreateFile {
            path: target.to_path_buf(),
            dir: target.parent().map_or_else(PathBuf::new, Path::to_path_buf),
            source,
        })?;
        let (index, counts) = (vec![Vec::new(); parts], vec![(0, 0); parts]);
        Ok(PartSpill { spill, target: target.to_path_buf(), index, counts, written: 0, reading: None })
    }

    fn error(&self, source: std::io::Error) -> WriteError {
        WriteError::WriteFile { path: self.target.clone(), source }
    }

    /// Appends `chunk` of part `part`.
    ///
    /// # Errors
    /// `WriteFile` when the disk refuses it.
    ///
    /// # Panics
    /// When the spill is being read back, or `part` is not one of its parts.
    pub fn push(&mut self, part: usize, chunk: Chunk<'_>) -> Result<(), WriteError> {
        assert!(self.reading.is_none(), "a part spill takes no chunks once it is read");
        let bytes = write_chunk(self.spill.writer(), chunk).map_err(|e| self.error(e))?;
        self.index[part].push((self.written, bytes));
        let counts = &mut self.counts[part];
        *counts = (chunk.end() as usize, counts.1 + chunk.triangles.len());
        self.written += bytes;
        Ok(())
    }

    /// Ends the writing: the parts can be read back (`replay`).
    ///
    /// # Errors
    /// `WriteFile` when the file cannot be flushed or opened again.
    pub fn finish(&mut self) -> Result<(), WriteError> {
        let file = self.spill.reread().map_err(|e| self.error(e))?;
        self.reading = Some(std::sync::Mutex::new(file));
        Ok(())
    }

    /// The vertices and triangles of part `part` pushed so far.
    pub fn counts(&self, part: usize) -> (usize, usize) {
        self.counts[part]
    }

    /// Gives the chunks of part `part`, in the order they were pushed, to `each`.
    ///
    /// # Errors
    /// `WriteFile` (as `E`) when the file cannot be read back; what `each` returns.
    ///
    /// # Panics
    /// Before `finish`.
    pub fn replay<E: From<WriteError>>(
        &self,
        part: usize,
        mut each: impl FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        use std::io::Seek;
        let file = self.reading.as_ref().expect("a part spill is read after `finish`");
        let mut bytes = Vec::new();
        let mut rebuilt = Rebuilt::default();
        for &(offset, len) in &self.index[part] {
            bytes.resize(len as usize, 0);
            {
                let mut file = file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                file.seek(std::io::SeekFrom::Start(offset))
                    .and_then(|_| file.read_exact(&mut bytes))
                    .map_err(|e| self.error(e))?;
            }
            let chunk = rebuilt.next(&mut &bytes[..]).map_err(|e| self.error(e))?;
            each(chunk)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_come_back_as_they_went_in_as_often_as_asked() {
        let dir = std::env::temp_dir().join(format!("mcube-spill-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.stl");
        let mut spill = MeshSpill::beside(&target).unwrap();
        let p = |k: u32| [k as f32, 0.5 * k as f32, -(k as f32)];
        let all: Vec<[f32; 3]> = (0..9).map(p).collect();
        // Vertices 0..4, then 2..7 (2 and 3 shared), then 6..9.
        let chunks: [(u32, u32, u32, Vec<[u32; 3]>); 3] = [
            (0, 0, 4, vec![[0, 1, 2], [1, 3, 2]]),
            (2, 4, 7, vec![[2, 3, 4], [4, 5, 6]]),
            (6, 7, 9, vec![[6, 7, 8]]),
        ];
        for (base, new_from, end, t) in &chunks {
            let positions = &all[*base as usize..*end as usize];
            spill.push(Chunk { base: *base, positions, new_from: *new_from, triangles: t }).unwrap();
        }
        for _ in 0..2 {
            let mut seen = Vec::new();
            spill
                .replay(|c: Chunk<'_>| -> Result<(), WriteError> {
                    seen.push((c.base, c.new_from, c.positions.to_vec(), c.triangles.to_vec()));
                    Ok(())
                })
                .unwrap();
            let expected: Vec<_> = chunks
                .iter()
                .map(|(b, n, e, t)| (*b, *n, all[*b as usize..*e as usize].to_vec(), t.clone()))
                .collect();
            assert_eq!(seen, expected);
        }
        drop(spill);
        // The temporary file went with it.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir(&dir).unwrap();
    }

    #[test]
    fn chunks_kept_with_normals_come_back_with_them() {
        let dir = std::env::temp_dir().join(format!("mcube-normal-spill-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut spill = MeshSpill::beside_final(&dir.join("out.ply")).unwrap();
        let p = |k: u32| [k as f32, 1.0, 2.0];
        let n = |k: u32| [0.0, (k as f32).sin(), (k as f32).cos()];
        let (all, normals): (Vec<_>, Vec<_>) = (0..7).map(|k| (p(k), n(k))).unzip();
        let chunks: [(u32, u32, u32, Vec<[u32; 3]>); 2] =
            [(0, 0, 4, vec![[0, 1, 2], [1, 3, 2]]), (2, 4, 7, vec![[2, 3, 4], [4, 5, 6]])];
        for (base, new_from, end, t) in &chunks {
            let positions = &all[*base as usize..*end as usize];
            let chunk = Chunk { base: *base, positions, new_from: *new_from, triangles: t };
            spill.push_with_normals(chunk, &normals[*new_from as usize..*end as usize]).unwrap();
        }
        let mut seen = Vec::new();
        spill
            .replay_with_normals(|c: Chunk<'_>, n| -> Result<(), WriteError> {
                seen.push((c.new_positions().to_vec(), c.triangles.to_vec(), n.unwrap().to_vec()));
                Ok(())
            })
            .unwrap();
        let expected: Vec<_> = chunks
            .iter()
            .map(|(_, f, e, t)| {
                let new = *f as usize..*e as usize;
                (all[new.clone()].to_vec(), t.clone(), normals[new].to_vec())
            })
            .collect();
        assert_eq!(seen, expected);
        drop(spill);
        std::fs::remove_dir(&dir).unwrap();
    }

    #[test]
    fn parts_come_back_each_in_its_order_whatever_the_interleaving() {
        let dir = std::env::temp_dir().join(format!("mcube-part-spill-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut spill = PartSpill::beside(&dir.join("labels"), 3).unwrap();
        let p = |k: u32, part: usize| [k as f32, part as f32, 0.25];
        // Part k: chunks of vertices 0..3, 1..5, 4..6, pushed round-robin, part 1 empty.
        let chunks: [(u32, u32, u32, Vec<[u32; 3]>); 3] =
            [(0, 0, 3, vec![[0, 1, 2]]), (1, 3, 5, vec![[1, 3, 4], [2, 4, 3]]), (4, 5, 6, vec![[4, 5, 5]])];
        for (base, new_from, end, t) in &chunks {
            for part in [0, 2] {
                let positions: Vec<[f32; 3]> = (*base..*end).map(|k| p(k, part)).collect();
                let chunk = Chunk { base: *base, positions: &positions, new_from: *new_from, triangles: t };
                spill.push(part, chunk).unwrap();
            }
        }
        spill.finish().unwrap();
        assert_eq!(spill.counts(0), (6, 4));
        assert_eq!(spill.counts(1), (0, 0));
        let seen: Vec<Vec<_>> = std::thread::scope(|scope| {
            let spill = &spill;
            let read = |part: usize| {
                scope.spawn(move || {
                    let mut seen = Vec::new();
                    spill
                        .replay(part, |c: Chunk<'_>| -> Result<(), WriteError> {
                            seen.push((c.base, c.new_from, c.positions.to_vec(), c.triangles.to_vec()));
                            Ok(())
                        })
                        .unwrap();
                    seen
                })
            };
            let handles: Vec<_> = (0..3).map(read).collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for part in [0, 2] {
            let expected: Vec<_> = chunks
                .iter()
                .map(|(b, n, e, t)| (*b, *n, (*b..*e).map(|k| p(k, part)).collect::<Vec<_>>(), t.clone()))
                .collect();
            assert_eq!(seen[part], expected);
        }
        assert!(seen[1].is_empty());
        drop(spill);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir(&dir).unwrap();
    }
}
