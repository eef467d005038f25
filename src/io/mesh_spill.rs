//! A streamed mesh kept on disk for the passes that read it again (component selection of
//! a mesh that is never whole): each chunk as the extraction made it (its first vertex id,
//! its first new vertex id, its new vertices and its triangles) written in order to one
//! temporary file beside the output (`.NAME.mesh.mcube-PID.part`, removed when dropped,
//! on failure and by the signal handler), and given back chunk by chunk, as often as
//! asked. The values are in the machine's byte order: the file never outlives the run. It
//! takes 12 bytes per vertex and 12 per triangle of disk, and two chunks of memory while
//! it is read.

use super::temp::Spill;
use super::WriteError;
use crate::mesh::Chunk;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The chunks written so far.
pub struct MeshSpill {
    spill: Spill,
    /// The output it is kept for (for messages).
    target: PathBuf,
    chunks: usize,
}

impl MeshSpill {
    /// An empty spill beside `target`.
    ///
    /// # Errors
    /// `CreateFile` when the file cannot be made.
    pub fn beside(target: &Path) -> Result<MeshSpill, WriteError> {
        let spill = Spill::beside(target, "mesh").map_err(|source| WriteError::CreateFile {
            path: target.to_path_buf(),
            dir: target.parent().map_or_else(PathBuf::new, Path::to_path_buf),
            source,
        })?;
        Ok(MeshSpill { spill, target: target.to_path_buf(), chunks: 0 })
    }

    fn error(&self, source: std::io::Error) -> WriteError {
        WriteError::WriteFile { path: self.target.clone(), source }
    }

    /// Appends `chunk`.
    ///
    /// # Errors
    /// `WriteFile` when the disk refuses it.
    pub fn push(&mut self, chunk: Chunk<'_>) -> Result<(), WriteError> {
        let fresh = chunk.new_positions();
        let head = [chunk.base, chunk.new_from, fresh.len() as u32, chunk.triangles.len() as u32];
        let out = self.spill.writer();
        let written = out
            .write_all(bytemuck::cast_slice(&head))
            .and_then(|()| out.write_all(bytemuck::cast_slice(fresh)))
            .and_then(|()| out.write_all(bytemuck::cast_slice(chunk.triangles)));
        written.map_err(|e| self.error(e))?;
        self.chunks += 1;
        Ok(())
    }

    /// Gives every chunk pushed, in order, to `each`.
    ///
    /// # Errors
    /// `WriteFile` (as `E`) when the file cannot be read back; what `each` returns.
    pub fn replay<E: From<WriteError>>(
        &mut self,
        mut each: impl FnMut(Chunk<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let file = self.spill.reread().map_err(|e| self.error(e))?;
        let mut input = std::io::BufReader::with_capacity(super::WRITE_BUFFER_BYTES, file);
        // The vertices from the current chunk's first id on.
        let mut positions: Vec<[f32; 3]> = Vec::new();
        let mut base = 0u32;
        let mut triangles: Vec<[u32; 3]> = Vec::new();
        for _ in 0..self.chunks {
            let mut head = [0u32; 4];
            input.read_exact(bytemuck::cast_slice_mut(&mut head)).map_err(|e| self.error(e))?;
            let [first, new_from, fresh, count] = head;
            let kept = new_from.checked_sub(first).zip(first.checked_sub(base));
            let (Some((old, drop)), true) = (kept, (base as usize + positions.len()) == new_from as usize)
            else {
                let bad =
                    std::io::Error::new(std::io::ErrorKind::InvalidData, "the mesh spill is out of order");
                return Err(self.error(bad).into());
            };
            debug_assert_eq!(old as usize + drop as usize, positions.len());
            positions.drain(..drop as usize);
            base = first;
            let at = positions.len();
            positions.resize(at + fresh as usize, [0.0; 3]);
            input.read_exact(bytemuck::cast_slice_mut(&mut positions[at..])).map_err(|e| self.error(e))?;
            triangles.resize(count as usize, [0; 3]);
            input.read_exact(bytemuck::cast_slice_mut(&mut triangles)).map_err(|e| self.error(e))?;
            each(Chunk { base, positions: &positions, new_from, triangles: &triangles })?;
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
}
