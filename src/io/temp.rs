//! Temporary files beside their targets: the `.NAME.mcube-PID.part` a mesh or report is
//! written into before it is renamed into place (`TempFile`), the section files a writer
//! keeps while it works (`Spill`), and the list of those not yet committed or removed,
//! which a signal handler empties (`remove_temp_files`).

use std::io::Write;
use std::path::{Path, PathBuf};

/// The buffer between a mesh writer and its file or stream. Writers that format blocks
/// larger than this (binary STL) have them handed straight through, without a copy.
pub(crate) const WRITE_BUFFER_BYTES: usize = 1 << 20;

/// The temporary files of this process not yet committed or removed, for `remove_temp_files`.
static TEMP_FILES: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn temp_files() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    TEMP_FILES.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes every temporary file this process has open and not committed (for a signal
/// handler: an interrupted run leaves no `.part` file behind). Returns how many it removed.
/// Their writers fail at their next write or at the rename.
pub fn remove_temp_files() -> usize {
    let mut files = temp_files();
    let removed = files.iter().filter(|p| std::fs::remove_file(p).is_ok()).count();
    files.clear();
    removed
}

/// The name of the temporary file for `target`: `.NAME.mcube-PID.part` in its folder, so a
/// file left by a killed process is recognisably mcube's and, once that process is gone,
/// stale (docs/reliability.md says how to clean them).
pub fn temp_name(target: &Path) -> PathBuf {
    let name = target.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let temp = format!(".{name}.mcube-{}.part", std::process::id());
    target.with_file_name(temp)
}

/// A temporary file beside its target, removed when dropped unless it was renamed into
/// place.
pub(super) struct TempFile {
    path: PathBuf,
}

impl TempFile {
    /// Creates `temp_name(target)`, private (0600) until committed. A file of that name
    /// already there was left by an earlier process with this process's id (ids are
    /// reused), so it is stale and replaced.
    pub(super) fn create(target: &Path) -> std::io::Result<(TempFile, std::fs::File)> {
        let path = temp_name(target);
        let open = || {
            let mut options = std::fs::OpenOptions::new();
            options.read(true).write(true).create_new(true);
            #[cfg(unix)]
            std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
            options.open(&path)
        };
        let file = match open() {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                std::fs::remove_file(&path)?;
                open()?
            }
            other => other?,
        };
        temp_files().push(path.clone());
        Ok((TempFile { path }, file))
    }

    /// Renames the file to `target`, with ordinary permissions.
    pub(super) fn persist(mut self, target: &Path) -> std::io::Result<()> {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&self.path, std::fs::Permissions::from_mode(0o644));
        }
        std::fs::rename(&self.path, target)?;
        forget(&self.path);
        self.path = PathBuf::new();
        Ok(())
    }
}

/// Takes `path` off the list `remove_temp_files` works from.
fn forget(path: &Path) {
    let mut files = temp_files();
    if let Some(i) = files.iter().position(|p| p == path) {
        files.swap_remove(i);
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.path.as_os_str().is_empty() {
            let _ = std::fs::remove_file(&self.path);
            forget(&self.path);
        }
    }
}

/// A temporary file a writer keeps beside its target while it works
/// (`.NAME.TAG.mcube-PID.part`), removed when dropped and by `remove_temp_files`.
pub(super) struct Spill {
    _temp: TempFile,
    file: std::io::BufWriter<std::fs::File>,
}

impl Spill {
    /// Creates the spill file `tag` for `target`.
    ///
    /// # Errors
    /// Creating it.
    pub(super) fn beside(target: &Path, tag: &str) -> std::io::Result<Spill> {
        let name = target.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let (temp, file) = TempFile::create(&target.with_file_name(format!("{name}.{tag}")))?;
        Ok(Spill { _temp: temp, file: std::io::BufWriter::with_capacity(WRITE_BUFFER_BYTES, file) })
    }

    /// Where to write.
    pub(super) fn writer(&mut self) -> &mut dyn Write {
        &mut self.file
    }

    /// Everything written so far, to be read from the start (the file stays; nothing
    /// more may be written to it).
    ///
    /// # Errors
    /// Flushing or reopening it.
    pub(super) fn reread(&mut self) -> std::io::Result<std::fs::File> {
        use std::io::Seek;
        self.file.flush()?;
        let mut file = self.file.get_ref().try_clone()?;
        file.seek(std::io::SeekFrom::Start(0))?;
        Ok(file)
    }

    /// Copies everything written into `out`, then removes the file.
    ///
    /// # Errors
    /// Reading it back, or what `out` returns.
    pub(super) fn copy_into(self, out: &mut dyn Write) -> std::io::Result<()> {
        use std::io::{Read, Seek};
        let mut file = self.file.into_inner().map_err(std::io::IntoInnerError::into_error)?;
        file.seek(std::io::SeekFrom::Start(0))?;
        let mut block = vec![0u8; WRITE_BUFFER_BYTES];
        loop {
            let n = file.read(&mut block)?;
            if n == 0 {
                return Ok(());
            }
            out.write_all(&block[..n])?;
        }
    }
}
