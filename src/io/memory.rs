//! The memory limit of a run: the most a reader may allocate for one sample buffer (the
//! largest allocation a volume makes, decoded or decompressed), checked before the buffer
//! exists. The limit is process-wide: the pipeline sets it at the start of each run from
//! its settings (by default the memory available on the machine at that moment, Linux's
//! `MemAvailable`), so every reader applies it without a parameter of its own.
//!
//! It bounds what a header can make mcube allocate; it does not account for the mesh,
//! which grows with the surface found rather than with what a header declares.

use std::sync::atomic::{AtomicU64, Ordering};

/// The limit in bytes; `u64::MAX` when none is set.
static LIMIT: AtomicU64 = AtomicU64::new(u64::MAX);

/// Sets the limit for the buffers allocated from now on.
pub fn set_memory_limit(bytes: u64) {
    LIMIT.store(bytes, Ordering::Relaxed);
}

/// The limit in bytes (`u64::MAX`: none).
pub fn memory_limit() -> u64 {
    LIMIT.load(Ordering::Relaxed)
}

/// The memory available for new allocations without swapping (`MemAvailable` of
/// /proc/meminfo), or `None` where the system does not say.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// The peak resident memory of this process (`VmHWM` of /proc/self/status), in bytes;
/// `None` where the system does not say.
pub fn peak_resident_memory() -> Option<u64> {
    status_bytes("VmHWM:")
}

/// The resident memory of this process now (`VmRSS` of /proc/self/status), in bytes;
/// `None` where the system does not say.
pub fn resident_memory() -> Option<u64> {
    status_bytes("VmRSS:")
}

/// The value of the /proc/self/status line that starts with `key`, given in kB.
fn status_bytes(key: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// Starts the peak that `peak_resident_memory` reports again from the memory resident now
/// (Linux: 5 written to /proc/self/clear_refs); whether it could.
pub fn reset_peak_resident_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// "7.2 GB", "512 MB", "980 KB", "12 bytes": a size for a message.
pub fn describe_bytes(bytes: u64) -> String {
    const UNITS: [(u64, &str); 4] = [(1 << 40, "TB"), (1 << 30, "GB"), (1 << 20, "MB"), (1 << 10, "KB")];
    match UNITS.iter().find(|(unit, _)| bytes >= *unit) {
        Some((unit, name)) => {
            let v = bytes as f64 / *unit as f64;
            let v = if v >= 100.0 { format!("{v:.0}") } else { format!("{v:.1}") };
            format!("{} {name}", v.strip_suffix(".0").unwrap_or(&v))
        }
        None => format!("{bytes} bytes"),
    }
}

/// Parses a size as a user writes it: bytes ("1048576"), or a number with a unit K, M, G
/// or T (powers of 1024, optionally followed by "B" or "iB": "8G", "1.5GiB", "512MB").
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let scale: u64 = match unit.to_ascii_uppercase().as_str() {
        "" | "B" => 1,
        "K" | "KB" | "KIB" => 1 << 10,
        "M" | "MB" | "MIB" => 1 << 20,
        "G" | "GB" | "GIB" => 1 << 30,
        "T" | "TB" | "TIB" => 1 << 40,
        _ => return Err(format!("unknown unit {unit:?}; use K, M, G or T")),
    };
    let value: f64 = number.trim().parse().map_err(|_| format!("{number:?} is not a number"))?;
    let bytes = value * scale as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("{t} is not a size of at least one byte"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::{describe_bytes, parse_size};

    #[test]
    fn sizes_parse_and_print() {
        assert_eq!(parse_size("1048576"), Ok(1 << 20));
        assert_eq!(parse_size("8G"), Ok(8 << 30));
        assert_eq!(parse_size("1.5GiB"), Ok(3 << 29));
        assert_eq!(parse_size("512 mb"), Ok(512 << 20));
        assert!(parse_size("0").is_err() && parse_size("-1G").is_err() && parse_size("3X").is_err());
        assert!(parse_size("1e30T").is_err() && parse_size("NaN").is_err() && parse_size("").is_err());
        assert_eq!(describe_bytes(7_730_941_133), "7.2 GB");
        assert_eq!(describe_bytes(512 << 20), "512 MB");
        assert_eq!(describe_bytes(12), "12 bytes");
    }
}
