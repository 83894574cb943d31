//! gaitlab's own CSV layouts for markers and forces (documented in docs/formats.md).
//!
//! Markers:
//! ```text
//! # gaitlab-markers v1
//! # rate_hz = 100
//! # units = mm
//! time_s,RASI_x,RASI_y,RASI_z,...
//! ```
//! Forces (N, m, N·m; `<name>` "right"/"left" assigns the foot):
//! ```text
//! # gaitlab-forces v1
//! # rate_hz = 1000
//! time_s,<name>_fx,<name>_fy,<name>_fz,<name>_copx,<name>_copy,<name>_copz,<name>_tx,<name>_ty,<name>_tz
//! ```

use super::{ForcePlate, LengthUnit, Side};
use crate::error::{Error, Result};
use crate::math::{Vec3, nan3};
use std::collections::BTreeMap;
use std::path::Path;

/// Which gaitlab CSV layout a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CsvKind {
    Markers,
    Forces,
}

struct CsvFile {
    kind: CsvKind,
    meta: BTreeMap<String, (String, usize)>,
    header: Vec<String>,
    header_line: usize,
    rows: Vec<(usize, Vec<f64>)>,
}

fn parse(path: &Path, text: &str) -> Result<CsvFile> {
    let mut lines = text.lines().enumerate().peekable();
    let first = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let kind = match first {
        "# gaitlab-markers v1" => CsvKind::Markers,
        "# gaitlab-forces v1" => CsvKind::Forces,
        _ => {
            return Err(Error::format(
                path,
                "line 1",
                "expected '# gaitlab-markers v1' or '# gaitlab-forces v1'",
            ));
        }
    };
    let mut meta = BTreeMap::new();
    while let Some((i, l)) = lines.peek() {
        let Some(rest) = l.trim().strip_prefix('#') else {
            break;
        };
        if let Some((k, v)) = rest.split_once('=') {
            meta.insert(k.trim().to_string(), (v.trim().to_string(), i + 1));
        }
        lines.next();
    }
    let (hi, hl) = lines
        .next()
        .ok_or_else(|| Error::format(path, "header", "no column-name line"))?;
    let header: Vec<String> = hl.split(',').map(|s| s.trim().to_string()).collect();
    let mut rows = Vec::new();
    for (i, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = l.split(',').collect();
        if fields.len() != header.len() {
            return Err(Error::format(
                path,
                format!("line {}", i + 1),
                format!("expected {} columns, found {}", header.len(), fields.len()),
            ));
        }
        let mut row = Vec::with_capacity(fields.len());
        for (c, f) in fields.iter().enumerate() {
            let f = f.trim();
            let v = if f.is_empty() || f.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                f.parse::<f64>().map_err(|_| {
                    Error::format(
                        path,
                        format!("line {}, column {} ({})", i + 1, c + 1, header[c]),
                        format!("expected a number, found '{f}'"),
                    )
                })?
            };
            row.push(v);
        }
        rows.push((i + 1, row));
    }
    Ok(CsvFile {
        kind,
        meta,
        header,
        header_line: hi + 1,
        rows,
    })
}

/// Which layout a CSV file holds (reads the first line only).
pub fn kind(path: &Path) -> Result<CsvKind> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    Ok(parse(path, &text)?.kind)
}

fn rate(path: &Path, f: &CsvFile) -> Result<f64> {
    let (v, line) = f
        .meta
        .get("rate_hz")
        .ok_or_else(|| Error::format(path, "header", "missing '# rate_hz = ...'"))?;
    let r: f64 = v.parse().map_err(|_| {
        Error::format(
            path,
            format!("line {line}"),
            format!("rate_hz: expected a number, found '{v}'"),
        )
    })?;
    if !(r > 0.0 && r.is_finite()) {
        return Err(Error::format(
            path,
            format!("line {line}"),
            format!("rate_hz must be > 0, found {r}"),
        ));
    }
    Ok(r)
}

/// Markers read from a gaitlab CSV.
#[derive(Debug)]
pub struct CsvMarkers {
    pub rate_hz: f64,
    pub units: LengthUnit,
    pub labels: Vec<String>,
    /// Per label, per frame (m); NaN gaps.
    pub data: Vec<Vec<Vec3>>,
    /// Time of the first row (s).
    pub start_time_s: f64,
}

/// Markers from a gaitlab CSV.
pub fn read_markers(path: &Path) -> Result<CsvMarkers> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    let f = parse(path, &text)?;
    if f.kind != CsvKind::Markers {
        return Err(Error::format(
            path,
            "line 1",
            "this is a gaitlab forces file, markers expected",
        ));
    }
    let rate_hz = rate(path, &f)?;
    let (u, uline) = f.meta.get("units").cloned().unwrap_or(("m".into(), 0));
    let units = LengthUnit::parse(&u).ok_or_else(|| {
        Error::format(
            path,
            format!("line {uline}"),
            format!("units: unknown length unit '{u}' (expected mm, cm or m)"),
        )
    })?;
    if f.header.first().map(String::as_str) != Some("time_s") || (f.header.len() - 1) % 3 != 0 {
        return Err(Error::format(
            path,
            format!("line {}", f.header_line),
            "expected 'time_s' then <name>_x,<name>_y,<name>_z per marker",
        ));
    }
    let mut labels = Vec::new();
    for c in f.header[1..].chunks(3) {
        let stem = c[0]
            .strip_suffix("_x")
            .filter(|s| c[1] == format!("{s}_y") && c[2] == format!("{s}_z"));
        let Some(stem) = stem else {
            return Err(Error::format(
                path,
                format!("line {}", f.header_line),
                format!(
                    "columns '{}', '{}', '{}' are not <name>_x, <name>_y, <name>_z",
                    c[0], c[1], c[2]
                ),
            ));
        };
        labels.push(stem.to_string());
    }
    let k = units.to_m();
    let data = (0..labels.len())
        .map(|m| {
            f.rows
                .iter()
                .map(|(_, r)| {
                    let v = Vec3::new(r[1 + 3 * m], r[2 + 3 * m], r[3 + 3 * m]) * k;
                    if crate::math::is_finite3(&v) && v != Vec3::zeros() {
                        v
                    } else {
                        nan3()
                    }
                })
                .collect()
        })
        .collect();
    let start_time_s = f.rows.first().map_or(0.0, |(_, r)| r[0]);
    Ok(CsvMarkers {
        rate_hz,
        units,
        labels,
        data,
        start_time_s,
    })
}

/// Forces from a gaitlab CSV (lab frame of the file).
pub(crate) fn read_forces(path: &Path, threshold_n: f64) -> Result<Vec<ForcePlate>> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    let f = parse(path, &text)?;
    if f.kind != CsvKind::Forces {
        return Err(Error::format(
            path,
            "line 1",
            "this is a gaitlab markers file, forces expected",
        ));
    }
    let rate_hz = rate(path, &f)?;
    const SUFFIX: [&str; 9] = ["_fx", "_fy", "_fz", "_copx", "_copy", "_copz", "_tx", "_ty", "_tz"];
    if f.header.first().map(String::as_str) != Some("time_s") || (f.header.len() - 1) % 9 != 0 {
        return Err(Error::format(
            path,
            format!("line {}", f.header_line),
            "expected 'time_s' then 9 columns per plate (<name>_fx ... <name>_tz)",
        ));
    }
    let start = f.rows.first().map_or(0.0, |(_, r)| r[0]);
    let mut plates = Vec::new();
    for (p, cols) in f.header[1..].chunks(9).enumerate() {
        let name = cols[0].strip_suffix("_fx").unwrap_or("").to_string();
        for (c, s) in cols.iter().zip(SUFFIX) {
            if *c != format!("{name}{s}") {
                return Err(Error::format(
                    path,
                    format!("line {}", f.header_line),
                    format!("column '{c}' should be '{name}{s}'"),
                ));
            }
        }
        let foot = match name.to_ascii_lowercase().as_str() {
            "right" | "r" => Some(Side::Right),
            "left" | "l" => Some(Side::Left),
            _ => None,
        };
        let base = 1 + 9 * p;
        let mut force = Vec::new();
        let mut moment = Vec::new();
        // Surface height: median COP y while loaded (the CSV is in the file's lab frame,
        // documented as Y up).
        let loaded: Vec<&Vec<f64>> = f
            .rows
            .iter()
            .map(|(_, r)| r)
            .filter(|r| r[base + 1] > threshold_n)
            .collect();
        let floor = crate::math::median(loaded.iter().map(|r| r[base + 4])).unwrap_or(0.0);
        let origin = Vec3::new(0.0, floor, 0.0);
        for (_, r) in &f.rows {
            let fv = Vec3::new(r[base], r[base + 1], r[base + 2]);
            let c = Vec3::new(r[base + 3], r[base + 4], r[base + 5]);
            let t = Vec3::new(r[base + 6], r[base + 7], r[base + 8]);
            let finite = crate::math::is_finite3;
            let loaded = fv.y.abs() > threshold_n;
            if !finite(&fv) || (loaded && !finite(&c)) {
                // Not given: NaN, repaired and reported by the force QA (not a silent zero).
                force.push(nan3());
                moment.push(nan3());
            } else if loaded {
                force.push(fv);
                // Free moment columns left empty are none.
                moment.push((c - origin).cross(&fv) + if finite(&t) { t } else { Vec3::zeros() });
            } else {
                force.push(Vec3::zeros());
                moment.push(Vec3::zeros());
            }
        }
        plates.push(ForcePlate {
            name,
            rate_hz,
            start_time_s: start,
            foot,
            corners: None,
            origin,
            force,
            moment,
            plate_type: 0,
            notes: vec![],
        });
    }
    Ok(plates)
}

/// Write markers (m) in the gaitlab CSV layout.
pub fn write_markers(
    out: &mut impl std::io::Write,
    rate_hz: f64,
    labels: &[String],
    data: &[Vec<Vec3>],
) -> std::io::Result<()> {
    writeln!(out, "# gaitlab-markers v1\n# rate_hz = {rate_hz}\n# units = m")?;
    write!(out, "time_s")?;
    for l in labels {
        write!(out, ",{l}_x,{l}_y,{l}_z")?;
    }
    writeln!(out)?;
    let n = data.first().map_or(0, Vec::len);
    for k in 0..n {
        write!(out, "{:.6}", k as f64 / rate_hz)?;
        for d in data {
            let p = d[k];
            if crate::math::is_finite3(&p) {
                write!(out, ",{:.9},{:.9},{:.9}", p.x, p.y, p.z)?;
            } else {
                write!(out, ",,,")?;
            }
        }
        writeln!(out)?;
    }
    Ok(())
}
