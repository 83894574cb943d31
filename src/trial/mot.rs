//! OpenSim .mot / .sto files: a generic table reader, and the ground-reaction
//! interpretation of `*force_v*`, `*force_p*`, `*torque_*` column groups.

use super::{ForcePlate, Side};
use crate::error::{Error, Result};
use crate::math::Vec3;
use std::collections::BTreeMap;
use std::path::Path;

/// A table read from a .mot/.sto file.
#[derive(Debug, Clone)]
pub struct StoTable {
    /// Header lines before `endheader`, as `key=value` where they have one.
    pub header: Vec<(String, String)>,
    pub columns: Vec<String>,
    /// Row-major values.
    pub rows: Vec<Vec<f64>>,
}

impl StoTable {
    /// Index of a column by name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
    /// All values of one column.
    pub fn values(&self, col: usize) -> Vec<f64> {
        self.rows.iter().map(|r| r[col]).collect()
    }
    /// Header value for `key`.
    pub fn header_value(&self, key: &str) -> Option<&str> {
        self.header
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(key))
            .map(|(_, v)| v.as_str())
    }
}

/// Read a .mot/.sto table.
pub fn read_table(path: &Path) -> Result<StoTable> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    parse_table(path, &text)
}

/// Parse .mot/.sto text (`path` for messages only).
pub fn parse_table(path: &Path, text: &str) -> Result<StoTable> {
    let lines: Vec<&str> = text.lines().collect();
    let end = lines
        .iter()
        .position(|l| l.trim().eq_ignore_ascii_case("endheader"))
        .ok_or_else(|| Error::format(path, "header", "no 'endheader' line"))?;
    let header: Vec<(String, String)> = lines[..end]
        .iter()
        .map(|l| match l.split_once('=') {
            Some((k, v)) => (k.trim().to_string(), v.trim().to_string()),
            None => (l.trim().to_string(), String::new()),
        })
        .collect();
    let mut idx = end + 1;
    while idx < lines.len() && lines[idx].trim().is_empty() {
        idx += 1;
    }
    if idx >= lines.len() {
        return Err(Error::format(
            path,
            format!("line {}", idx + 1),
            "no column-name line after 'endheader'",
        ));
    }
    let columns: Vec<String> = lines[idx].split_whitespace().map(str::to_string).collect();
    let n = columns.len();
    let mut rows = Vec::new();
    for (li, line) in lines.iter().enumerate().skip(idx + 1) {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != n {
            return Err(Error::format(
                path,
                format!("line {}", li + 1),
                format!("expected {n} columns, found {}", fields.len()),
            ));
        }
        let mut row = Vec::with_capacity(n);
        for (c, f) in fields.iter().enumerate() {
            let v = f.parse::<f64>().map_err(|_| {
                Error::format(
                    path,
                    format!("line {}, column {} ({})", li + 1, c + 1, columns[c]),
                    format!("expected a number, found '{f}'"),
                )
            })?;
            row.push(v);
        }
        rows.push(row);
    }
    if let Some(n_rows) = header_usize(&header, "nRows")
        && n_rows != rows.len()
    {
        return Err(Error::format(
            path,
            format!("line {}", lines.len()),
            format!(
                "truncated: header says nRows={n_rows}, the file holds {} rows",
                rows.len()
            ),
        ));
    }
    Ok(StoTable { header, columns, rows })
}

fn header_usize(header: &[(String, String)], key: &str) -> Option<usize> {
    header
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case(key))
        .and_then(|(_, v)| v.parse().ok())
}

#[derive(Default)]
struct Group {
    force: [Option<usize>; 3],
    point: [Option<usize>; 3],
    torque: [Option<usize>; 3],
}

/// Split a column name `A force B _v x` into (group key, quantity, axis).
fn parse_column(name: &str) -> Option<(String, char, usize)> {
    let axis = match name.chars().last()? {
        'x' | 'X' => 0,
        'y' | 'Y' => 1,
        'z' | 'Z' => 2,
        _ => return None,
    };
    let stem = &name[..name.len() - 1];
    if let Some(i) = stem.find("force") {
        let (a, rest) = (&stem[..i], &stem[i + 5..]);
        if let Some(b) = rest.strip_suffix("_v") {
            return Some((format!("{a}|{b}"), 'v', axis));
        }
        if let Some(b) = rest.strip_suffix("_p") {
            return Some((format!("{a}|{b}"), 'p', axis));
        }
    }
    if let Some(i) = stem.find("torque") {
        let (a, rest) = (&stem[..i], &stem[i + 6..]);
        if let Some(b) = rest.strip_suffix('_') {
            return Some((format!("{a}|{b}"), 't', axis));
        }
    }
    None
}

/// Side named in a group key: `_r`/`r_`/`right` or `_l`/`l_`/`left` tokens.
fn side_of(key: &str) -> Option<Side> {
    let tokens: Vec<String> = key
        .split(['_', '|'])
        .filter(|t| !t.is_empty())
        .map(|t| t.to_ascii_lowercase())
        .collect();
    let has = |a: &str, b: &str| tokens.iter().any(|t| t == a || t == b);
    match (has("r", "right"), has("l", "left")) {
        (true, false) => Some(Side::Right),
        (false, true) => Some(Side::Left),
        _ => None,
    }
}

fn display_name(key: &str) -> String {
    let (a, b) = key.split_once('|').unwrap_or((key, ""));
    let s = format!("{}{}", a.trim_end_matches('_'), b);
    if s.is_empty() { "ground".into() } else { s }
}

/// Ground reactions from a .mot/.sto file, in the file's lab frame (N, m, N·m).
/// While a foot is unloaded (vertical force below `threshold_n`) the file's COP is junk:
/// force and moment are set to zero there, so the COP is never used.
pub(crate) fn read_forces(path: &Path, threshold_n: f64, up_axis: Option<usize>) -> Result<Vec<ForcePlate>> {
    let table = read_table(path)?;
    forces_from_table(path, &table, threshold_n, up_axis)
}

/// Interpret a parsed table as ground reactions (see [`read_forces`]).
pub fn forces_from_table(
    path: &Path,
    table: &StoTable,
    threshold_n: f64,
    up_axis: Option<usize>,
) -> Result<Vec<ForcePlate>> {
    let time_col = table
        .columns
        .iter()
        .position(|c| c.eq_ignore_ascii_case("time"))
        .ok_or_else(|| Error::format(path, "column names", "no 'time' column"))?;
    let mut groups: BTreeMap<String, Group> = BTreeMap::new();
    for (i, c) in table.columns.iter().enumerate() {
        if let Some((key, q, axis)) = parse_column(c) {
            let g = groups.entry(key).or_default();
            match q {
                'v' => g.force[axis] = Some(i),
                'p' => g.point[axis] = Some(i),
                _ => g.torque[axis] = Some(i),
            }
        }
    }
    // Torque-only groups belong to the force group with the same key; drop incomplete ones.
    groups.retain(|_, g| g.force.iter().any(Option::is_some));
    if groups.is_empty() {
        return Err(Error::format(
            path,
            "column names",
            "no ground-reaction force columns (expected *force_vx, *force_vy, *force_vz)",
        ));
    }
    let times = table.values(time_col);
    let n = times.len();
    if n < 2 {
        return Err(Error::format(path, "data", "fewer than 2 rows"));
    }
    let mut rate_hz = (n - 1) as f64 / (times[n - 1] - times[0]);
    // Printed times round the rate (1000 Hz reads as 999.9999...): snap to a whole number.
    if (rate_hz - rate_hz.round()).abs() < 1e-6 * rate_hz {
        rate_hz = rate_hz.round();
    }
    if !(rate_hz > 0.0 && rate_hz.is_finite()) {
        return Err(Error::format(path, "column time", "times do not increase"));
    }
    // Times may be printed with few decimals (600 Hz to 4 decimals): check the spacing is
    // uniform to within half a sample, then use the uniform grid.
    let dt = 1.0 / rate_hz;
    for (k, t) in times.iter().enumerate() {
        if (t - (times[0] + k as f64 * dt)).abs() > 0.5 * dt {
            return Err(Error::format(
                path,
                format!("row {}", k + 1),
                format!("time {t} is off the uniform {rate_hz:.3} Hz grid"),
            ));
        }
    }
    // Vertical axis: given, or the axis carrying the largest total force.
    let up_axis = up_axis.unwrap_or_else(|| {
        let mut sums = [0.0f64; 3];
        for g in groups.values() {
            for (a, s) in sums.iter_mut().enumerate() {
                if let Some(c) = g.force[a] {
                    *s += table.rows.iter().map(|r| r[c].abs()).sum::<f64>();
                }
            }
        }
        (0..3).max_by(|&a, &b| sums[a].total_cmp(&sums[b])).unwrap_or(1)
    });
    let mut plates = Vec::new();
    for (key, g) in &groups {
        let name = display_name(key);
        let col = |idx: [Option<usize>; 3], what: &str, required: bool| -> Result<Vec<Vec3>> {
            // Missing torque components are zero; force and point need all three.
            if required {
                for (a, c) in idx.iter().enumerate() {
                    if c.is_none() {
                        return Err(Error::format(
                            path,
                            "column names",
                            format!("force group '{name}' has no {what} {} column", ["x", "y", "z"][a]),
                        ));
                    }
                }
            }
            let get = |r: &Vec<f64>, a: usize| idx[a].map_or(0.0, |c| r[c]);
            Ok(table
                .rows
                .iter()
                .map(|r| Vec3::new(get(r, 0), get(r, 1), get(r, 2)))
                .collect())
        };
        let force = col(g.force, "force", true)?;
        let point = col(g.point, "point (COP)", true)?;
        let torque = col(g.torque, "torque", false)?;
        // Reference point on the floor: the median COP height while loaded.
        let loaded: Vec<usize> = (0..n).filter(|&k| force[k][up_axis].abs() > threshold_n).collect();
        let floor = crate::math::median(loaded.iter().map(|&k| point[k][up_axis])).unwrap_or(0.0);
        let mut origin = Vec3::zeros();
        origin[up_axis] = floor;
        let mut f_out = Vec::with_capacity(n);
        let mut m_out = Vec::with_capacity(n);
        let mut masked = 0usize;
        for k in 0..n {
            let finite = crate::math::is_finite3;
            let loaded = force[k][up_axis].abs() > threshold_n;
            if !finite(&force[k]) || (loaded && !(finite(&point[k]) && finite(&torque[k]))) {
                // A sample the file does not give: NaN, for the force QA to repair and report
                // (set to zero it would pass for an unloaded plate inside a stance).
                f_out.push(crate::math::nan3());
                m_out.push(crate::math::nan3());
            } else if loaded {
                f_out.push(force[k]);
                m_out.push((point[k] - origin).cross(&force[k]) + torque[k]);
            } else {
                if force[k].norm() > 0.0 || point[k].norm() > 0.0 {
                    masked += 1;
                }
                f_out.push(Vec3::zeros());
                m_out.push(Vec3::zeros());
            }
        }
        let mut notes = Vec::new();
        if masked > 0 {
            notes.push(format!(
                "{masked} unloaded samples (|F_vertical| ≤ {threshold_n} N) set to zero; their COP is not used"
            ));
        }
        plates.push(ForcePlate {
            name,
            rate_hz,
            start_time_s: times[0],
            foot: side_of(key),
            corners: None,
            origin,
            force: f_out,
            moment: m_out,
            plate_type: 0,
            notes,
        });
    }
    Ok(plates)
}

/// Write an OpenSim storage table (version 1 header with nRows/nColumns/inDegrees).
pub(crate) fn write_table(
    out: &mut impl std::io::Write,
    name: &str,
    in_degrees: bool,
    columns: &[String],
    rows: &[Vec<f64>],
) -> std::io::Result<()> {
    writeln!(out, "{name}")?;
    writeln!(out, "version=1")?;
    writeln!(out, "nRows={}", rows.len())?;
    writeln!(out, "nColumns={}", columns.len())?;
    writeln!(out, "inDegrees={}", if in_degrees { "yes" } else { "no" })?;
    writeln!(out, "endheader")?;
    writeln!(out, "{}", columns.join("\t"))?;
    for r in rows {
        let s: Vec<String> = r.iter().map(|v| format!("{v:.10e}")).collect();
        writeln!(out, "{}", s.join("\t"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn column_groups_are_recognised() {
        assert_eq!(parse_column("ground_force_vx"), Some(("ground_|".into(), 'v', 0)));
        assert_eq!(parse_column("1_ground_force_py"), Some(("1_ground_|".into(), 'p', 1)));
        assert_eq!(parse_column("ground_force_r_vz"), Some(("ground_|_r".into(), 'v', 2)));
        assert_eq!(parse_column("ground_torque_l_y"), Some(("ground_|_l".into(), 't', 1)));
        assert_eq!(parse_column("1_ground_torque_x"), Some(("1_ground_|".into(), 't', 0)));
        assert_eq!(side_of("ground_|_r"), Some(Side::Right));
        assert_eq!(side_of("1_ground_|"), None);
        assert_eq!(display_name("1_ground_|"), "1_ground");
        assert_eq!(display_name("ground_|_r"), "ground_r");
    }

    #[test]
    fn junk_cop_is_masked_and_wrench_reproduces_cop() {
        let text = "f\nversion=1\nnRows=3\nnColumns=8\nendheader\ntime ground_force_vx ground_force_vy ground_force_vz ground_force_px ground_force_py ground_force_pz ground_torque_y\n0 0 0 0 346 0 -502 0\n0.01 10 500 5 0.2 0 0.1 1.5\n0.02 0 3 0 900 0 900 0\n";
        let t = parse_table(Path::new("f.mot"), text).unwrap();
        let p = forces_from_table(Path::new("f.mot"), &t, 20.0, None).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].force[0], Vec3::zeros());
        assert_eq!(p[0].force[2], Vec3::zeros());
        // COP from the stored wrench: x = Mz/Fy, z = -Mx/Fy.
        let (f, m) = (p[0].force[1], p[0].moment[1]);
        assert!((m.z / f.y - 0.2).abs() < 1e-12);
        assert!((-m.x / f.y - 0.1).abs() < 1e-12);
        let free = m.y - ((-m.x / f.y) * f.x - (m.z / f.y) * f.z);
        assert!((free - 1.5).abs() < 1e-12);
    }
}
