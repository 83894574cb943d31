//! Low-level file output shared by every writer: atomic writes (a temporary file in the
//! same folder, then a rename), so a crash never leaves a half-written output, and the
//! numeric CSV tables.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Write `bytes` to `path` atomically: an existing file is replaced only by a complete one.
pub(crate) fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

fn csv_bytes(header: &[String], rows: impl Iterator<Item = Vec<f64>>) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header).map_err(|e| Error::Trial(e.to_string()))?;
    for r in rows {
        w.write_record(r.iter().map(|v| {
            if v.is_finite() {
                format!("{v:.9}")
            } else {
                String::new()
            }
        }))
        .map_err(|e| Error::Trial(e.to_string()))?;
    }
    w.into_inner().map_err(|e| Error::Trial(e.to_string()))
}

/// Write one CSV of numbers atomically (9 decimals; non-finite values as empty cells).
pub(crate) fn write_csv(path: &Path, header: &[String], rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    atomic_write(path, &csv_bytes(header, rows)?)
}

/// FNV-1a (64 bit) of a file's bytes, as 16 hex digits: enough to tell that an input
/// changed (not a cryptographic hash).
pub fn file_checksum(path: &Path) -> Result<(u64, String)> {
    let bytes = read_limited(path, MAX_DATA_BYTES)?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in &bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok((bytes.len() as u64, format!("{h:016x}")))
}

/// Largest manifest, settings file, protocol or small table read whole (bytes): far above
/// any real one, small enough that a wrong path cannot exhaust memory.
pub const MAX_TEXT_BYTES: u64 = 4 << 20;

/// Largest data file (C3D, TRC, MOT, ANC, CSV) read whole (bytes): an hour of 100 Hz
/// full-body markers with 16 EMG channels at 2 kHz fits well below it.
pub const MAX_DATA_BYTES: u64 = 4 << 30;

/// Read a regular file as UTF-8 text, refusing special files (FIFOs, devices: reading them
/// can block or never end) and files larger than `limit` bytes, naming the file.
pub fn read_text_limited(path: &Path, limit: u64) -> Result<String> {
    let bytes = read_limited(path, limit)?;
    String::from_utf8(bytes)
        .map_err(|e| Error::format(path, format!("byte {}", e.utf8_error().valid_up_to()), "not UTF-8 text"))
}

/// Read a regular file's bytes, refusing special files and files larger than `limit`.
pub(crate) fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::format(
            path,
            "",
            "not a regular file (a folder, FIFO or device): not read",
        ));
    }
    if meta.len() > limit {
        return Err(Error::format(
            path,
            "",
            format!(
                "{} bytes: larger than the {limit}-byte limit for this kind of file",
                meta.len()
            ),
        ));
    }
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // The limit holds even if the file grows while it is read.
    f.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > limit {
        return Err(Error::format(path, "", format!("larger than the {limit}-byte limit")));
    }
    Ok(bytes)
}
