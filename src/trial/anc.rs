//! Motion Analysis ANC (analog ASCII, EVaRT/Cortex): a header with the board, the bit depth
//! and the rate, then `Name`, `Rate` and `Range` rows (range in mV per channel), then one
//! row per sample: time, then integer A/D counts. Counts become volts as
//! counts · range / 2^(bits − 1) (bipolar boards: the counts span ± range).

use crate::error::{Error, Result};
use std::path::Path;

/// One analog channel in volts.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalogChannel {
    pub name: String,
    /// What the file says the channel is (a C3D's ANALOG:DESCRIPTIONS, e.g. "Gastrocnemius");
    /// empty when it says nothing.
    pub description: String,
    /// Side the file declares (a C3D's EMG:SIDE, Motion Lab Systems), if any.
    pub side: Option<super::Side>,
    pub rate_hz: f64,
    /// Input range (V): ± this for a bipolar board.
    pub range_v: f64,
    pub values_v: Vec<f64>,
}

/// An ANC recording.
#[derive(Debug, Clone, PartialEq)]
pub struct AncData {
    pub bit_depth: u32,
    pub bipolar: bool,
    /// Time of the first sample (s).
    pub start_time_s: f64,
    pub channels: Vec<AnalogChannel>,
}

/// Largest sample count accepted (8 h at 2 kHz): guards allocations against a bad header.
const MAX_SAMPLES: usize = 60_000_000;

/// Read an ANC file.
pub fn read(path: &Path) -> Result<AncData> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    parse(path, &text)
}

/// Parse ANC text (`path` names the file in errors).
pub fn parse(path: &Path, text: &str) -> Result<AncData> {
    let mut h = AncHeader::default();
    let mut rows: Vec<(usize, Vec<f64>)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        if h.names.is_none() || h.ranges.is_none() {
            h.read_line(path, line_no, line)?;
            continue;
        }
        if rows.len() >= MAX_SAMPLES {
            return Err(Error::format(
                path,
                format!("line {line_no}"),
                format!("more than {MAX_SAMPLES} samples"),
            ));
        }
        let n = h.names.as_ref().map_or(0, Vec::len);
        rows.push((line_no, data_row(path, line_no, line, n)?));
    }
    let (Some(names), Some(rates), Some(ranges)) = (h.names, h.rates, h.ranges) else {
        return Err(Error::format(path, "header", "no Name, Rate and Range rows"));
    };
    if rates.len() != names.len() || ranges.len() != names.len() {
        return Err(Error::format(
            path,
            "header",
            format!(
                "{} channel names, {} rates and {} ranges: they must match",
                names.len(),
                rates.len(),
                ranges.len()
            ),
        ));
    }
    if let Some(c) = h.declared_channels
        && c != names.len()
    {
        return Err(Error::format(
            path,
            "header",
            format!("#Channels says {c} but the Name row has {}", names.len()),
        ));
    }
    let bits = h
        .bit_depth
        .ok_or_else(|| Error::format(path, "header", "no BitDepth"))?;
    if rows.len() < 2 {
        return Err(Error::format(path, "data", "fewer than two samples"));
    }
    let full_scale = if h.bipolar {
        2f64.powi(bits as i32 - 1)
    } else {
        2f64.powi(bits as i32)
    };
    let start_time_s = rows[0].1[0];
    let channels = names
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let range_v = ranges[c] * 1e-3;
            AnalogChannel {
                name: name.clone(),
                description: String::new(),
                side: None,
                rate_hz: rates[c],
                range_v,
                values_v: rows.iter().map(|(_, r)| r[c + 1] * range_v / full_scale).collect(),
            }
        })
        .collect();
    Ok(AncData {
        bit_depth: bits,
        bipolar: h.bipolar,
        start_time_s,
        channels,
    })
}

/// What an ANC header says, read line by line until the data.
struct AncHeader {
    bit_depth: Option<u32>,
    bipolar: bool,
    declared_channels: Option<usize>,
    names: Option<Vec<String>>,
    rates: Option<Vec<f64>>,
    ranges: Option<Vec<f64>>,
}

impl Default for AncHeader {
    fn default() -> Self {
        AncHeader {
            bit_depth: None,
            bipolar: true,
            declared_channels: None,
            names: None,
            rates: None,
            ranges: None,
        }
    }
}

impl AncHeader {
    /// One header line: "Key:<tab>value" pairs, several per line, or a Name/Rate/Range row.
    fn read_line(&mut self, path: &Path, line_no: usize, line: &str) -> Result<()> {
        let at = || format!("line {line_no}");
        let field = |key: &str| -> Option<String> {
            let mut it = line.split('\t').map(str::trim);
            while let Some(t) = it.next() {
                if t.trim_end_matches(':') == key && t.ends_with(':') {
                    return it.next().map(str::to_string);
                }
            }
            None
        };
        if let Some(b) = field("BitDepth") {
            let v: u32 = b
                .parse()
                .map_err(|_| Error::format(path, at(), format!("BitDepth '{b}' is not a whole number")))?;
            if !(2..=32).contains(&v) {
                return Err(Error::format(path, at(), format!("BitDepth {v} (expected 2–32)")));
            }
            self.bit_depth = Some(v);
        }
        if let Some(p) = field("Polarity") {
            self.bipolar = !p.eq_ignore_ascii_case("unipolar");
        }
        if let Some(c) = field("#Channels") {
            self.declared_channels = Some(
                c.parse::<usize>()
                    .map_err(|_| Error::format(path, at(), format!("#Channels '{c}' is not a whole number")))?,
            );
        }
        let first = line.split('\t').next().unwrap_or("").trim();
        let cells: Vec<&str> = line
            .split('\t')
            .skip(1)
            .map(str::trim)
            .filter(|c| !c.is_empty())
            .collect();
        match first {
            "Name" => self.names = Some(cells.iter().map(|s| s.to_string()).collect()),
            "Rate" | "Range" => {
                let v: Vec<f64> = cells
                    .iter()
                    .map(|c| {
                        c.parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite() && *x > 0.0)
                            .ok_or_else(|| Error::format(path, at(), format!("{first} '{c}' is not a positive number")))
                    })
                    .collect::<Result<_>>()?;
                if first == "Rate" {
                    self.rates = Some(v);
                } else {
                    self.ranges = Some(v);
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// A data row: the time, then one count per channel (`n`).
fn data_row(path: &Path, line_no: usize, line: &str, n: usize) -> Result<Vec<f64>> {
    let at = || format!("line {line_no}");
    let cells: Vec<&str> = line.split('\t').map(str::trim).filter(|c| !c.is_empty()).collect();
    if cells.len() != n + 1 {
        return Err(Error::format(
            path,
            at(),
            format!("{} value(s), expected the time and {n} channel(s)", cells.len()),
        ));
    }
    cells
        .iter()
        .map(|c| {
            c.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| Error::format(path, at(), format!("'{c}' is not a number")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "File_Type:\tAnalog R/C ASCII\tGeneration#:\t2\nBoard_Type:\tNI\tPolarity:\tBipolar\nTrial_Name:\tx\tTrial#:\t1\tDuration(Sec.):\t0.001\t#Channels:\t2\nBitDepth:\t16\tPreciseRate:\t2000.0\n\nName\tSOL\tTA\nRate\t2000\t2000\nRange\t2500\t1000\n";

    /// Counts to volts by hand: 16-bit bipolar, ±2500 mV → 1 count = 2.5 V / 32768.
    #[test]
    fn counts_become_volts() {
        let text = format!("{HEAD}0.000000\t-197\t32767\n0.000500\t16384\t-32768\n");
        let d = parse(Path::new("t.anc"), &text).unwrap();
        assert_eq!(d.channels.len(), 2);
        let sol = &d.channels[0];
        assert!((sol.values_v[0] - (-197.0 * 2.5 / 32768.0)).abs() < 1e-15);
        assert!((sol.values_v[1] - 1.25).abs() < 1e-15, "half scale is half the range");
        assert!((d.channels[1].values_v[1] + 1.0).abs() < 1e-15, "−32768 is −range");
        assert_eq!(sol.rate_hz, 2000.0);
    }

    #[test]
    fn bad_rows_and_headers_are_named() {
        let e = parse(Path::new("t.anc"), &format!("{HEAD}0.0\t1\t2\n0.0005\t3\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 10") && e.contains("2 value(s), expected the time and 2"),
            "{e}"
        );
        let e = parse(Path::new("t.anc"), &format!("{HEAD}0.0\t1\tabc\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 9") && e.contains("'abc'"), "{e}");
        let wrong = HEAD.replace("#Channels:\t2", "#Channels:\t3");
        let e = parse(Path::new("t.anc"), &format!("{wrong}0.0\t1\t2\n0.1\t1\t2\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("#Channels says 3"), "{e}");
    }
}
