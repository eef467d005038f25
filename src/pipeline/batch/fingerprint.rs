//! What makes a finished job still current: a hash of the settings it ran with and a
//! fingerprint of its input files. A job is redone when either changes.
//!
//! The settings hash is SHA-256 (FIPS 180-4) of the settings' full description (every
//! option, resolved, including the job's own series and overrides), so any option that can
//! change the output changes the hash. The input fingerprint is SHA-256 of each file's
//! path, size and modification time in nanoseconds (cheap: one `stat` per file), or with
//! `content` of each file's bytes too (reads everything; catches a file rewritten with
//! its old size and time). Both are shortened to 16 bytes of hex: collisions by accident
//! are out of reach, and neither is a security measure.

use crate::io::dicom::FileStat;
use crate::pipeline::Settings;
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The hash of the settings a job runs with.
pub fn settings_hash(settings: &Settings) -> String {
    hex(&Sha256::digest(format!("{settings:?}").as_bytes()))
}

/// The fingerprint of `files` (in the given order), from their sizes and times as stated
/// (the walk that found them took them), and with `content` from their bytes too.
///
/// # Errors
/// With `content`, the first file that cannot be read (its path and the cause).
pub fn input_fingerprint(
    files: &[(PathBuf, FileStat)],
    content: bool,
) -> Result<String, (PathBuf, std::io::Error)> {
    let mut h = Sha256::new();
    for (f, stat) in files {
        h.update(f.as_os_str().as_encoded_bytes());
        h.update([0]);
        h.update(stat.size.to_le_bytes());
        h.update(stat.modified_ns.to_le_bytes());
        if content {
            hash_content(f, &mut h).map_err(|e| (f.clone(), e))?;
        }
    }
    Ok(hex(&h.finalize()))
}

/// The size and time of each of `files` now.
///
/// # Errors
/// The first file that cannot be read (its path and the cause).
pub fn stat_all(files: &[PathBuf]) -> Result<Vec<(PathBuf, FileStat)>, (PathBuf, std::io::Error)> {
    files
        .iter()
        .map(|f| std::fs::metadata(f).map(|m| (f.clone(), FileStat::of(&m))).map_err(|e| (f.clone(), e)))
        .collect()
}

/// A hash of anything that formats (the discovery cache's key).
pub(super) fn hash_text(text: &str) -> String {
    hex(&Sha256::digest(text.as_bytes()))
}

fn hash_content(path: &Path, h: &mut Sha256) -> std::io::Result<()> {
    let mut file = std::fs::File::open(path)?;
    let mut buf = vec![0u8; 1 << 20];
    loop {
        match file.read(&mut buf)? {
            0 => return Ok(()),
            n => h.update(&buf[..n]),
        }
    }
}

/// The first 16 bytes as lowercase hex.
fn hex(digest: &[u8]) -> String {
    digest.iter().take(16).map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_hash_follows_every_option() {
        let a = settings_hash(&Settings::at_iso(300.0));
        assert_eq!(a, settings_hash(&Settings::at_iso(300.0)));
        assert_eq!(a.len(), 32);
        assert_ne!(a, settings_hash(&Settings::at_iso(300.5)));
        let smoother = Settings { cap: false, ..Settings::at_iso(300.0) };
        assert_ne!(a, settings_hash(&smoother));
    }

    #[test]
    fn fingerprint_follows_size_time_and_content() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.nii");
        std::fs::write(&f, b"abcd").unwrap();
        let now = || stat_all(std::slice::from_ref(&f)).unwrap();
        let first = input_fingerprint(&now(), false).unwrap();
        let with_content = input_fingerprint(&now(), true).unwrap();
        assert_ne!(first, with_content);
        let time = std::fs::metadata(&f).unwrap().modified().unwrap();
        std::fs::write(&f, b"abce").unwrap();
        std::fs::File::options().write(true).open(&f).unwrap().set_modified(time).unwrap();
        assert_eq!(input_fingerprint(&now(), false).unwrap(), first, "same size and time");
        assert_ne!(input_fingerprint(&now(), true).unwrap(), with_content, "new content");
        std::fs::write(&f, b"abcde").unwrap();
        assert_ne!(input_fingerprint(&now(), false).unwrap(), first);
        assert!(stat_all(&[dir.path().join("gone")]).is_err());
    }
}
