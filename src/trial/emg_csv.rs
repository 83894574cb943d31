//! EMG as CSV (docs/formats.md): `#` comment lines, a header `time_s,<channel>,…` and one row
//! per sample at a uniform rate. Values are volts unless a column's name ends with its unit
//! in brackets: `TA [mV]`, `SOL [uV]` (µV also accepted).

use super::anc::AnalogChannel;
use crate::error::{Error, Result};
use std::path::Path;

/// Channels of an EMG CSV file and the time of its first sample (s).
pub fn read(path: &Path) -> Result<(f64, Vec<AnalogChannel>)> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    parse(path, &text)
}

pub fn parse(path: &Path, text: &str) -> Result<(f64, Vec<AnalogChannel>)> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((head_line, head)) = lines.next() else {
        return Err(Error::format(path, "header", "the file holds no header row"));
    };
    let cols: Vec<&str> = head.split(',').map(str::trim).collect();
    if cols.first().map(|c| c.eq_ignore_ascii_case("time_s")) != Some(true) || cols.len() < 2 {
        return Err(Error::format(
            path,
            format!("line {head_line}"),
            "the header must be time_s followed by one column per channel",
        ));
    }
    let mut channels: Vec<(String, f64)> = Vec::new();
    for c in &cols[1..] {
        let (name, unit) = match c.rsplit_once('[') {
            Some((n, u)) => (n.trim(), u.trim_end_matches(']').trim()),
            None => (*c, "V"),
        };
        let k = match unit {
            "V" | "v" => 1.0,
            "mV" | "mv" => 1e-3,
            "uV" | "µV" | "uv" => 1e-6,
            other => {
                return Err(Error::format(
                    path,
                    format!("line {head_line}, column {c}"),
                    format!("unit '{other}' is not V, mV or uV"),
                ));
            }
        };
        if name.is_empty() {
            return Err(Error::format(
                path,
                format!("line {head_line}"),
                "a channel column has no name",
            ));
        }
        channels.push((name.to_string(), k));
    }
    let mut times = Vec::new();
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); channels.len()];
    for (line, row) in lines {
        let cells: Vec<&str> = row.split(',').map(str::trim).collect();
        if cells.len() != cols.len() {
            return Err(Error::format(
                path,
                format!("line {line}"),
                format!("{} cells, the header has {}", cells.len(), cols.len()),
            ));
        }
        let num = |i: usize| -> Result<f64> {
            cells[i].parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::format(
                    path,
                    format!("line {line}, column {}", cols[i]),
                    format!("'{}' is not a number", cells[i]),
                )
            })
        };
        times.push(num(0)?);
        for (c, v) in values.iter_mut().enumerate() {
            v.push(num(c + 1)? * channels[c].1);
        }
    }
    if times.len() < 2 {
        return Err(Error::format(path, "rows", "fewer than two samples"));
    }
    let mut dts: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    let first_bad = dts.iter().position(|d| !(*d > 0.0));
    dts.sort_by(f64::total_cmp);
    let dt = dts[dts.len() / 2];
    if let Some(i) = first_bad {
        return Err(Error::format(
            path,
            "time_s",
            format!("time does not increase at sample {}", i + 2),
        ));
    }
    if let Some(i) = times.windows(2).position(|w| ((w[1] - w[0]) - dt).abs() > 0.01 * dt) {
        return Err(Error::format(
            path,
            "time_s",
            format!(
                "samples {} to {} are {:.6} s apart, the rate's step is {dt:.6} s: EMG must be sampled uniformly",
                i + 1,
                i + 2,
                times[i + 1] - times[i]
            ),
        ));
    }
    let rate = 1.0 / ((times[times.len() - 1] - times[0]) / (times.len() - 1) as f64);
    Ok((
        times[0],
        channels
            .into_iter()
            .zip(values)
            .map(|((name, _), values_v)| AnalogChannel {
                name,
                description: String::new(),
                side: None,
                rate_hz: rate,
                range_v: f64::NAN,
                values_v,
            })
            .collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_rate_and_bad_rows() {
        let p = Path::new("e.csv");
        let (t0, c) = parse(
            p,
            "# EMG\ntime_s,SOL,TA [mV]\n0.5,0.001,2\n0.501,0.002,3\n0.502,0.003,4\n",
        )
        .unwrap();
        assert_eq!(t0, 0.5);
        assert!((c[0].rate_hz - 1000.0).abs() < 1e-6);
        assert_eq!((c[1].name.as_str(), c[1].values_v[2]), ("TA", 4e-3));
        let e = parse(p, "time_s,SOL\n0,1\n0.001\n").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("1 cells"), "{e}");
        let e = parse(p, "time_s,SOL\n0,1\n0.001,x\n").unwrap_err().to_string();
        assert!(e.contains("line 3, column SOL"), "{e}");
        let e = parse(p, "time_s,SOL\n0,1\n0.001,1\n0.003,1\n0.004,1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("uniformly"), "{e}");
        let e = parse(p, "time_s,SOL [kV]\n0,1\n").unwrap_err().to_string();
        assert!(e.contains("kV"), "{e}");
    }
}
