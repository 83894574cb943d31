//! Low-level file output shared by every writer: atomic writes (a temporary file in the
//! same folder, then a rename), so a crash never leaves a half-written output, and the
//! numeric CSV tables.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Write `bytes` to `path` atomically: an existing file is replaced only by a complete one.
/// Temporaries that dead processes of this machine left in the folder (killed mid-write)
/// are removed first.
pub(crate) fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    clean_stale(dir);
    let tmp = dir.join(format!(".{name}.tmp-{}-{}", host(), std::process::id()));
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

/// A new, empty staging folder inside `dir` (a run's outputs are written there, then moved
/// into place); stale ones of dead processes are removed first.
pub(crate) fn staging_dir(dir: &Path) -> Result<std::path::PathBuf> {
    clean_stale(dir);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let p = dir.join(format!("{STAGING_PREFIX}{}-{}-{nanos}", host(), std::process::id()));
    std::fs::create_dir(&p).map_err(|e| Error::io(&p, e))?;
    Ok(p)
}

const STAGING_PREFIX: &str = ".gaitlab-staging-";

/// This machine's name (temporaries carry it: on a folder shared between cluster nodes only
/// this node's dead processes are known dead).
fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| {
            h.trim()
                .chars()
                .filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '.')
                .collect()
        })
        .unwrap_or_default()
}

/// The host and process that made a temporary or staging name, when it is one.
fn temp_owner(name: &str) -> Option<(Option<String>, u32)> {
    if let Some(rest) = name.strip_prefix(STAGING_PREFIX) {
        let mut it = rest.rsplitn(3, '-');
        let (_nanos, pid, host) = (it.next()?, it.next()?, it.next()?);
        return Some((Some(host.to_string()), pid.parse().ok()?));
    }
    if !name.starts_with('.') {
        return None;
    }
    let (_, suffix) = name.rsplit_once(".tmp-")?;
    match suffix.rsplit_once('-') {
        Some((host, pid)) => Some((Some(host.to_string()), pid.parse().ok()?)),
        // Before temporaries named their host.
        None => Some((None, suffix.parse().ok()?)),
    }
}

/// Remove the temporaries and staging folders in `dir` whose process (on this machine) is
/// gone. Without /proc nothing is known dead and nothing is removed.
pub(crate) fn clean_stale(dir: &Path) {
    let proc_ = Path::new("/proc");
    if !proc_.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let me = host();
    for e in entries.flatten() {
        let name = e.file_name();
        let Some((h, pid)) = name.to_str().and_then(temp_owner) else {
            continue;
        };
        let here = h.as_deref().is_none_or(|h| h == me);
        if !here || pid == std::process::id() || proc_.join(pid.to_string()).exists() {
            continue;
        }
        let p = e.path();
        let _ = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
    }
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

/// FNV-1a (64 bit) of some bytes, as 16 hex digits: enough to tell that content changed
/// (not a cryptographic hash).
pub fn fnv1a_hex(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// A file's size and [`fnv1a_hex`] checksum: enough to tell that an input changed.
pub fn file_checksum(path: &Path) -> Result<(u64, String)> {
    let bytes = read_limited(path, MAX_DATA_BYTES)?;
    Ok((bytes.len() as u64, fnv1a_hex(&bytes)))
}

/// Largest manifest, settings file, protocol or small table read whole (bytes): far above
/// any real one, small enough that a wrong path cannot exhaust memory.
/// The process' peak resident set (MB), from /proc/self/status `VmHWM` (Linux; None elsewhere).
pub fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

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
