//! TRC marker files (OpenSim / Motion Analysis): tab- or space-separated, mm or m,
//! tolerant of irregular whitespace in the header.

use super::LengthUnit;
use crate::error::{Error, Result};
use crate::math::{Vec3, nan3};
use std::path::Path;

/// Marker data as stored in a TRC file (lab frame, converted to metres).
#[derive(Debug)]
pub struct TrcData {
    pub rate_hz: f64,
    pub units: LengthUnit,
    pub first_frame: u32,
    pub labels: Vec<String>,
    /// Per label, per frame (m); NaN for empty cells.
    pub data: Vec<Vec<Vec3>>,
    /// Time of the first row (s).
    pub start_time_s: f64,
    pub warnings: Vec<String>,
}

fn split_fields(line: &str) -> Vec<&str> {
    if line.contains('\t') {
        line.split('\t').map(str::trim).collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// Read a TRC file.
pub fn read(path: &Path) -> Result<TrcData> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    parse(path, &text)
}

/// Parse TRC text (`path` is used in messages only).
pub fn parse(path: &Path, text: &str) -> Result<TrcData> {
    let lines: Vec<&str> = text.lines().collect();
    let err = |line: usize, msg: String| Error::format(path, format!("line {line}"), msg);
    let h = TrcHeader::read(path, &lines)?;
    let name_fields = split_fields(lines[3]);
    if name_fields.len() < 2 || !name_fields[0].to_ascii_lowercase().starts_with("frame") {
        return Err(err(4, "expected 'Frame#  Time  <marker names>'".into()));
    }
    let labels: Vec<String> = name_fields[2..]
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| s.to_string())
        .collect();
    let mut warnings = Vec::new();
    if labels.len() != h.num_markers {
        warnings.push(format!(
            "{}: header says NumMarkers {}, line 4 names {}; using the names",
            path.display(),
            h.num_markers,
            labels.len()
        ));
    }
    let n = labels.len();
    let scale = h.units.to_m();
    // The header's frame count is a claim: the file's lines bound the allocation.
    let mut data = vec![Vec::with_capacity(h.num_frames.min(lines.len())); n];
    let mut start_time_s = 0.0;
    let mut rows = 0usize;
    for (li, line) in lines.iter().enumerate().skip(5) {
        if line.trim().is_empty() {
            continue;
        }
        let (time, points) = data_row(path, li + 1, line, &labels, scale)?;
        if rows == 0 {
            start_time_s = time;
        }
        for (track, p) in data.iter_mut().zip(points) {
            track.push(p);
        }
        rows += 1;
    }
    if rows < h.num_frames {
        return Err(Error::format(
            path,
            format!("line {}", lines.len()),
            format!(
                "truncated: header says NumFrames {}, the file holds {rows} frames",
                h.num_frames
            ),
        ));
    }
    if rows > h.num_frames {
        warnings.push(format!(
            "{}: header says NumFrames {}, the file holds {rows}; using all rows",
            path.display(),
            h.num_frames
        ));
    }
    Ok(TrcData {
        rate_hz: h.rate_hz,
        units: h.units,
        first_frame: h.first_frame,
        labels,
        data,
        start_time_s,
        warnings,
    })
}

/// The TRC header's values (lines 1–3).
struct TrcHeader {
    rate_hz: f64,
    num_frames: usize,
    num_markers: usize,
    units: LengthUnit,
    first_frame: u32,
}

impl TrcHeader {
    fn read(path: &Path, lines: &[&str]) -> Result<TrcHeader> {
        let err = |line: usize, msg: String| Error::format(path, format!("line {line}"), msg);
        if lines.len() < 5 {
            return Err(err(
                lines.len().max(1),
                "truncated header: a TRC file has 5 header lines".into(),
            ));
        }
        if !lines[0].trim_start().starts_with("PathFileType") {
            return Err(err(1, "expected 'PathFileType' on the first line".into()));
        }
        let keys: Vec<&str> = lines[1].split_whitespace().collect();
        let values: Vec<&str> = lines[2].split_whitespace().collect();
        if keys.len() != values.len() {
            return Err(err(
                3,
                format!(
                    "{} header values for {} header keys on line 2",
                    values.len(),
                    keys.len()
                ),
            ));
        }
        let get = |k: &str| keys.iter().position(|x| x.eq_ignore_ascii_case(k)).map(|i| values[i]);
        let num = |k: &str| -> Result<f64> {
            let v = get(k).ok_or_else(|| err(2, format!("header key '{k}' missing")))?;
            v.parse::<f64>()
                .map_err(|_| err(3, format!("{k}: expected a number, found '{v}'")))
        };
        let rate_hz = num("DataRate")?;
        if !(rate_hz > 0.0 && rate_hz.is_finite()) {
            return Err(err(3, format!("DataRate must be > 0, found {rate_hz}")));
        }
        let count = |k: &str| -> Result<usize> {
            let v = num(k)?;
            if v >= 0.0 && v.is_finite() {
                Ok(v as usize)
            } else {
                Err(err(3, format!("{k} must be a count ≥ 0, found {v}")))
            }
        };
        let num_frames = count("NumFrames")?;
        let num_markers = count("NumMarkers")?;
        let units_str = get("Units").ok_or_else(|| err(2, "header key 'Units' missing".into()))?;
        let units = LengthUnit::parse(units_str).ok_or_else(|| {
            err(
                3,
                format!("Units: unknown length unit '{units_str}' (expected mm, cm or m)"),
            )
        })?;
        let first_frame = get("OrigDataStartFrame")
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .map(|v| v.clamp(1.0, u32::MAX as f64) as u32)
            .unwrap_or(1);
        Ok(TrcHeader {
            rate_hz,
            num_frames,
            num_markers,
            units,
            first_frame,
        })
    }
}

/// One data row: its time and each marker's position (m; NaN where empty or all zeros).
fn data_row(path: &Path, line_no: usize, line: &str, labels: &[String], scale: f64) -> Result<(f64, Vec<Vec3>)> {
    let n = labels.len();
    let mut fields = split_fields(line);
    // Trailing empty fields (a tab at the end of the line) are not columns.
    while fields.len() > 2 + 3 * n && fields.last() == Some(&"") {
        fields.pop();
    }
    if fields.len() != 2 + 3 * n {
        return Err(Error::format(
            path,
            format!("line {line_no}"),
            format!(
                "expected {} columns (Frame#, Time and 3 × {n} markers), found {}",
                2 + 3 * n,
                fields.len()
            ),
        ));
    }
    let time: f64 = fields[1].parse().map_err(|_| {
        Error::format(
            path,
            format!("line {line_no}, column 2 (Time)"),
            format!("expected a number, found '{}'", fields[1]),
        )
    })?;
    let mut out = Vec::with_capacity(n);
    for m in 0..n {
        let mut p = [0.0; 3];
        let mut empty = false;
        for (c, pc) in p.iter_mut().enumerate() {
            let col = 2 + 3 * m + c;
            let s = fields[col];
            if s.is_empty() || s.eq_ignore_ascii_case("nan") {
                empty = true;
                continue;
            }
            *pc = s.parse::<f64>().map_err(|_| {
                Error::format(
                    path,
                    format!(
                        "line {line_no}, column {} ({} {})",
                        col + 1,
                        labels[m],
                        ["X", "Y", "Z"][c]
                    ),
                    format!("expected a number, found '{s}'"),
                )
            })?;
        }
        let v = Vec3::new(p[0], p[1], p[2]) * scale;
        out.push(if empty || v == Vec3::zeros() { nan3() } else { v });
    }
    Ok((time, out))
}

/// Write marker trajectories (m) as a TRC file in mm (OpenSim layout).
pub fn write(
    out: &mut impl std::io::Write,
    file_name: &str,
    rate_hz: f64,
    labels: &[String],
    data: &[Vec<Vec3>],
) -> std::io::Result<()> {
    let frames = data.first().map_or(0, |d| d.len());
    writeln!(out, "PathFileType\t4\t(X/Y/Z)\t{file_name}")?;
    writeln!(
        out,
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames"
    )?;
    writeln!(
        out,
        "{rate_hz:.2}\t{rate_hz:.2}\t{frames}\t{}\tmm\t{rate_hz:.2}\t1\t{frames}",
        labels.len()
    )?;
    write!(out, "Frame#\tTime")?;
    for l in labels {
        write!(out, "\t{l}\t\t")?;
    }
    writeln!(out)?;
    write!(out, "\t")?;
    for i in 1..=labels.len() {
        write!(out, "\tX{i}\tY{i}\tZ{i}")?;
    }
    writeln!(out)?;
    writeln!(out)?;
    for k in 0..frames {
        write!(out, "{}\t{:.6}", k + 1, k as f64 / rate_hz)?;
        for d in data {
            let p = d[k] * 1000.0;
            if crate::math::is_finite3(&p) {
                write!(out, "\t{:.6}\t{:.6}\t{:.6}", p.x, p.y, p.z)?;
            } else {
                write!(out, "\t\t\t")?;
            }
        }
        writeln!(out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "PathFileType  4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n  100.0\t\t  100.0\t\t2\t2\tmm\t100\t1\t2\nFrame#\tTime\tA\t\t\tB\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n1\t0.00\t1\t2\t3\t\t\t\n2\t0.01\t4\t5\t6\t7\t8\t9\n";

    #[test]
    fn parses_irregular_header_and_empty_cells() {
        let t = parse(Path::new("x.trc"), SAMPLE).unwrap();
        assert_eq!(t.rate_hz, 100.0);
        assert_eq!(t.labels, vec!["A", "B"]);
        assert!((t.data[0][0] - Vec3::new(0.001, 0.002, 0.003)).norm() < 1e-15);
        assert!(t.data[1][0].x.is_nan());
        assert!((t.data[1][1].z - 0.009).abs() < 1e-15);
    }

    #[test]
    fn round_trips_through_the_writer() {
        let t = parse(Path::new("x.trc"), SAMPLE).unwrap();
        let mut buf = Vec::new();
        write(&mut buf, "y.trc", 100.0, &t.labels, &t.data).unwrap();
        let u = parse(Path::new("y.trc"), std::str::from_utf8(&buf).unwrap()).unwrap();
        assert_eq!(u.labels, t.labels);
        for (a, b) in t.data.iter().zip(&u.data) {
            for (p, q) in a.iter().zip(b) {
                assert!(p.x.is_nan() && q.x.is_nan() || (p - q).norm() < 1e-12);
            }
        }
    }
}
