//! Normative data as published: .xlsx/.xls/.ods workbooks (read with calamine) and the wide
//! layout of their sheets — the variable name in the first column, the cycle in the second,
//! then one column per statistic per group, under one or two header rows:
//!
//! ```text
//! Angle | % Gait Cycle | Very Slow |      |      | Slow | …      (row 1: groups, merged)
//!       |              | -1sd      | mean | +1sd | -1sd | …      (row 2: statistics)
//! Hip…  | 0.00         | 12.99     | 22.8 | 32.7 | …
//! ```
//!
//! or with the statistic in the group's header (`FreeMean`, `FreeSd`). Statistics: `mean`,
//! `sd`/`std`, `-1sd`, `+1sd`. A sheet in the long layout (a `variable` column) is read as
//! the CSV is. Sheets that hold no joint variable (EMG, ground reactions, events, ANOVA)
//! are skipped and said so.

use super::Row;
use crate::error::{Error, Result};

/// One cell of a sheet.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Cell {
    Empty,
    Text(String),
    Number(f64),
}

impl Cell {
    fn text(&self) -> Option<&str> {
        match self {
            Cell::Text(s) if !s.trim().is_empty() => Some(s.trim()),
            _ => None,
        }
    }
    fn number(&self) -> Option<f64> {
        match self {
            Cell::Number(x) => Some(*x),
            Cell::Text(s) => s.trim().parse().ok(),
            Cell::Empty => None,
        }
    }
    fn as_csv(&self) -> String {
        match self {
            Cell::Empty => String::new(),
            Cell::Text(s) => s.clone(),
            Cell::Number(x) => format!("{x}"),
        }
    }
}

/// A sheet: its name and cells by row.
pub(crate) struct Sheet {
    pub name: Option<String>,
    pub rows: Vec<Vec<Cell>>,
}

/// A workbook's bytes start so: zip (xlsx, ods) or OLE compound file (xls).
pub(crate) fn is_workbook(bytes: &[u8]) -> bool {
    bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(&[0xD0, 0xCF, 0x11, 0xE0, 0xA1, 0xB1, 0x1A, 0xE1])
}

/// Largest sheet a normative workbook may hold: far above any published set (Schwartz 2008:
/// 2 730 rows × 17 columns), small enough that a far-off cell cannot exhaust memory.
const MAX_ROWS: u32 = 100_000;
const MAX_COLUMNS: u32 = 1_000;

/// The sheets of an .xlsx workbook, read cell by cell (no dense range is allocated before the
/// sheet's extent is known to be bounded).
fn read_xlsx(name: &str, bytes: &[u8]) -> Option<Result<Vec<Sheet>>> {
    use calamine::{DataRef, Reader};
    let mut book = calamine::Xlsx::new(std::io::Cursor::new(bytes.to_vec())).ok()?;
    let mut out = Vec::new();
    for sheet in book.sheet_names() {
        let mut reader = match book.worksheet_cells_reader(&sheet) {
            Ok(r) => r,
            Err(e) => return Some(Err(Error::Trial(format!("{name}, sheet '{sheet}': {e}")))),
        };
        let mut cells: Vec<((u32, u32), Cell)> = Vec::new();
        loop {
            let c = match reader.next_cell() {
                Ok(Some(c)) => c,
                Ok(None) => break,
                Err(e) => return Some(Err(Error::Trial(format!("{name}, sheet '{sheet}': {e}")))),
            };
            let (r, col) = c.get_position();
            if r >= MAX_ROWS || col >= MAX_COLUMNS {
                return Some(Err(Error::Trial(format!(
                    "{name}, sheet '{sheet}': a cell at row {} column {} lies beyond the {MAX_ROWS} rows × {MAX_COLUMNS} columns a normative sheet may hold",
                    r + 1,
                    col + 1
                ))));
            }
            let v = match c.get_value() {
                DataRef::Int(i) => Cell::Number(*i as f64),
                DataRef::Float(x) => Cell::Number(*x),
                DataRef::String(s) | DataRef::DateTimeIso(s) | DataRef::DurationIso(s) => Cell::Text(s.clone()),
                DataRef::SharedString(s) => Cell::Text(s.to_string()),
                DataRef::Bool(b) => Cell::Text(b.to_string()),
                DataRef::DateTime(d) => Cell::Number(d.as_f64()),
                DataRef::Error(_) | DataRef::Empty => continue,
            };
            cells.push(((r, col), v));
        }
        drop(reader);
        let (r0, c0) = cells
            .iter()
            .fold((u32::MAX, u32::MAX), |(a, b), ((r, c), _)| (a.min(*r), b.min(*c)));
        let mut rows: Vec<Vec<Cell>> = Vec::new();
        for ((r, c), v) in cells {
            let (r, c) = ((r - r0) as usize, (c - c0) as usize);
            if rows.len() <= r {
                rows.resize(r + 1, Vec::new());
            }
            if rows[r].len() <= c {
                rows[r].resize(c + 1, Cell::Empty);
            }
            rows[r][c] = v;
        }
        out.push(Sheet {
            name: Some(sheet),
            rows,
        });
    }
    Some(Ok(out))
}

/// The sheets of a workbook.
pub(crate) fn read_workbook(name: &str, bytes: Vec<u8>) -> Result<Vec<Sheet>> {
    use calamine::{Data, Reader};
    if bytes.starts_with(b"PK\x03\x04")
        && let Some(sheets) = read_xlsx(name, &bytes)
    {
        return sheets;
    }
    let mut book = calamine::open_workbook_auto_from_rs(std::io::Cursor::new(bytes))
        .map_err(|e| Error::Trial(format!("{name}: not a readable .xlsx/.xls/.ods workbook: {e}")))?;
    let mut out = Vec::new();
    for sheet in book.sheet_names() {
        let range = book
            .worksheet_range(&sheet)
            .map_err(|e| Error::Trial(format!("{name}, sheet '{sheet}': {e}")))?;
        let rows = range
            .rows()
            .map(|r| {
                r.iter()
                    .map(|c| match c {
                        Data::Int(i) => Cell::Number(*i as f64),
                        Data::Float(x) => Cell::Number(*x),
                        Data::String(s) | Data::DateTimeIso(s) | Data::DurationIso(s) => Cell::Text(s.clone()),
                        Data::Bool(b) => Cell::Text(b.to_string()),
                        Data::DateTime(d) => Cell::Number(d.as_f64()),
                        Data::Error(_) | Data::Empty => Cell::Empty,
                    })
                    .collect()
            })
            .collect();
        out.push(Sheet {
            name: Some(sheet),
            rows,
        });
    }
    Ok(out)
}

/// CSV text as a sheet (a wide-layout sheet saved as CSV).
pub(crate) fn csv_sheet(name: &str, text: &str) -> Result<Sheet> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| Error::Trial(format!("{name} line {}: {e}", i + 1)))?;
        rows.push(
            rec.iter()
                .map(|s| {
                    let s = s.trim();
                    if s.is_empty() {
                        Cell::Empty
                    } else if let Ok(x) = s.parse::<f64>() {
                        Cell::Number(x)
                    } else {
                        Cell::Text(s.to_string())
                    }
                })
                .collect(),
        );
    }
    Ok(Sheet { name: None, rows })
}

/// The layouts a file may have, for the error of one that fits neither.
pub(crate) const LAYOUTS: &str = "expected the long layout (columns `variable`, a cycle column \
    `cycle_pct`, `cycle_fraction` or `gait_cycle_fraction`, `mean` and `sd` or \
    `mean_minus_1sd`/`mean_plus_1sd`) or the wide layout of the published sheets (the variable \
    in the first column, the % gait cycle in the second, then per group a `mean` column and \
    `sd`, `-1sd` or `+1sd` columns under one or two header rows)";

/// The sheet's header row holds a `variable` column: the long layout.
pub(crate) fn is_long(sheet: &Sheet) -> bool {
    sheet
        .rows
        .iter()
        .find(|r| r.iter().any(|c| c.text().is_some()))
        .is_some_and(|r| {
            r.iter()
                .any(|c| c.text().is_some_and(|t| t.eq_ignore_ascii_case("variable")))
        })
}

/// A long-layout sheet as CSV text.
pub(crate) fn as_csv_text(sheet: &Sheet) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let width = sheet.rows.iter().map(Vec::len).max().unwrap_or(0);
    for r in sheet.rows.iter().filter(|r| r.iter().any(|c| *c != Cell::Empty)) {
        let mut cells: Vec<String> = r.iter().map(Cell::as_csv).collect();
        cells.resize(width, String::new());
        let _ = w.write_record(&cells);
    }
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stat {
    Mean,
    Sd,
    Minus,
    Plus,
}

/// A header text's statistic and what is left of it (the group): "FreeMean" → (Mean,
/// "Free"), "-1sd" → (Minus, ""), "Very Slow" → None.
fn stat_of(text: &str) -> Option<(Stat, String)> {
    let t: String = text.chars().filter(|c| !c.is_whitespace() && *c != '_').collect();
    let low = t.to_ascii_lowercase();
    let ends = [
        ("mean-1sd", Stat::Minus),
        ("mean+1sd", Stat::Plus),
        ("meanminus1sd", Stat::Minus),
        ("meanplus1sd", Stat::Plus),
        ("meanminussd", Stat::Minus),
        ("meanplussd", Stat::Plus),
        ("-1sd", Stat::Minus),
        ("+1sd", Stat::Plus),
        ("minus1sd", Stat::Minus),
        ("plus1sd", Stat::Plus),
        ("-sd", Stat::Minus),
        ("+sd", Stat::Plus),
        ("mean", Stat::Mean),
        ("stdev", Stat::Sd),
        ("std", Stat::Sd),
        ("sd", Stat::Sd),
    ];
    ends.iter()
        .find(|(e, _)| low.ends_with(e))
        .map(|(e, s)| (*s, t[..t.len() - e.len()].to_string()))
}

/// Per group, the columns of its statistics.
#[derive(Debug, Default, Clone)]
struct GroupColumns {
    name: String,
    mean: Option<usize>,
    sd: Option<usize>,
    minus: Option<usize>,
    plus: Option<usize>,
}

/// The rows of a wide-layout sheet, and what was skipped (for the notes). `sheet_table`
/// names the sheet's table for the variables' lookup (its own name or that of its first
/// header cell, "Angle", "Moment", "Power").
pub(crate) fn wide_rows(file: &str, sheet: &Sheet, notes: &mut Vec<String>) -> Result<Vec<Row>> {
    let where_ = match &sheet.name {
        Some(s) => format!("{file}, sheet '{s}'"),
        None => file.to_string(),
    };
    let first_data = sheet
        .rows
        .iter()
        .position(|r| r.first().and_then(Cell::text).is_some() && r.get(1).and_then(Cell::number).is_some());
    let Some(first_data) = first_data else {
        return Err(Error::Trial(format!(
            "{where_}: no data row (a name, then a number): {LAYOUTS}"
        )));
    };
    let headers: Vec<&Vec<Cell>> = sheet.rows[..first_data]
        .iter()
        .filter(|r| r.iter().any(|c| c.text().is_some()))
        .collect();
    if headers.is_empty() {
        return Err(Error::Trial(format!(
            "{where_}: no header row above the data: {LAYOUTS}"
        )));
    }
    let width = sheet.rows.iter().map(Vec::len).max().unwrap_or(0);
    let mut groups = group_columns(&headers, width, 2);
    groups.retain(|g| g.mean.is_some() && (g.sd.is_some() || g.minus.is_some() || g.plus.is_some()));
    if groups.is_empty() {
        return Err(Error::Trial(format!(
            "{where_}: no group with a mean and a spread column found in the header: {LAYOUTS}"
        )));
    }
    // A sheet's own name wins over its first header cell (the EMG sheet of the formatted
    // Schwartz workbook heads its muscles "Angle").
    let named_other = sheet.name.as_deref().is_some_and(|s| {
        let s = s.to_ascii_lowercase();
        [
            "emg",
            "ground",
            "force",
            "event",
            "anova",
            "guide",
            "temporal",
            "characteristic",
        ]
        .iter()
        .any(|k| s.contains(k))
    });
    let table = sheet
        .name
        .as_deref()
        .filter(|s| super::table_kind(s).is_some())
        .map(str::to_string)
        .or_else(|| {
            if named_other {
                return None;
            }
            let h = headers[0].first().and_then(Cell::text)?.to_ascii_lowercase();
            let t = if h.starts_with("angle") || h.starts_with("rotation") {
                "joint_angles"
            } else if h.starts_with("moment") {
                "joint_moments"
            } else if h.starts_with("power") {
                "joint_powers"
            } else {
                return None;
            };
            Some(t.to_string())
        });
    let data = &sheet.rows[first_data..];
    // The cycle column holds fractions (0–1) or percent (0–100), whatever its header says.
    let cycle_max = data
        .iter()
        .filter_map(|r| r.get(1).and_then(Cell::number))
        .fold(f64::NEG_INFINITY, f64::max);
    let scale = if cycle_max <= 1.0 + 1e-9 { 100.0 } else { 1.0 };
    let mut rows = Vec::new();
    let mut seen: Vec<String> = Vec::new();
    let mut current: Option<(String, f64)> = None;
    let mut skipping = false;
    for (k, r) in data.iter().enumerate() {
        let line = first_data + k + 1;
        let (Some(var), Some(x)) = (r.first().and_then(Cell::text), r.get(1).and_then(Cell::number)) else {
            continue;
        };
        // A block restarts when the name changes or the cycle runs back to its start; a
        // second block under a name already read is a labelling slip of the sheet (the
        // published Schwartz 2008 sheet names its knee ab/adduction moments "Knee
        // Ext/Flexion" a second time) and is skipped, not merged into the first.
        let restart = current.as_ref().is_none_or(|(v, last)| v != var || x <= *last);
        if restart {
            skipping = seen.iter().any(|s| s == var);
            if skipping {
                notes.push(format!(
                    "{where_} row {line}: a second block named '{var}' (check the sheet's labels); skipped"
                ));
            } else {
                seen.push(var.to_string());
            }
        }
        current = Some((var.to_string(), x));
        if skipping {
            continue;
        }
        let pct = x * scale;
        if !(-1e-6..=100.0 + 1e-6).contains(&pct) {
            return Err(Error::Trial(format!(
                "{where_} row {line}: cycle {x} lies outside 0–100 % (or 0–1)"
            )));
        }
        for g in &groups {
            let num = |c: Option<usize>| c.and_then(|c| r.get(c)).and_then(Cell::number);
            let Some(mean) = num(g.mean) else { continue };
            let (lower, upper) = match (num(g.sd), num(g.minus), num(g.plus)) {
                (_, Some(lo), Some(hi)) => (lo, hi),
                (Some(sd), _, _) => (mean - sd.abs(), mean + sd.abs()),
                (None, Some(lo), None) => (lo, 2.0 * mean - lo),
                (None, None, Some(hi)) => (2.0 * mean - hi, hi),
                (None, None, None) => continue,
            };
            rows.push(Row {
                sheet: table.clone(),
                variable: var.to_string(),
                group: g.name.clone(),
                pct,
                mean,
                lower,
                upper,
            });
        }
    }
    Ok(rows)
}

/// The groups' statistic columns from column `first` on: the group from the first header
/// row (carried right over merged cells), the statistic from the lowest row naming one.
fn group_columns(headers: &[&Vec<Cell>], width: usize, first: usize) -> Vec<GroupColumns> {
    let mut groups: Vec<GroupColumns> = Vec::new();
    let mut carried = String::new();
    for c in first..width {
        let own = |h: &Vec<Cell>| h.get(c).and_then(Cell::text).map(str::to_string);
        if let Some(t) = own(headers[0]) {
            carried = stat_of(&t).map_or(t.clone(), |(_, g)| g);
        }
        let Some(stat) = headers.iter().rev().filter_map(|h| own(h)).find_map(|t| stat_of(&t)) else {
            continue;
        };
        let group = carried.trim().to_string();
        let i = match groups.iter().position(|g| g.name == group) {
            Some(i) => i,
            None => {
                groups.push(GroupColumns {
                    name: group,
                    ..Default::default()
                });
                groups.len() - 1
            }
        };
        let slot = match stat.0 {
            Stat::Mean => &mut groups[i].mean,
            Stat::Sd => &mut groups[i].sd,
            Stat::Minus => &mut groups[i].minus,
            Stat::Plus => &mut groups[i].plus,
        };
        slot.get_or_insert(c);
    }
    groups
}

/// A sheet of one value per parameter and group (the Schwartz "Cycle Events", a
/// "Temporal Spatial Parameters" summary): (name, group, mean, SD).
pub(crate) fn parameter_rows(sheet: &Sheet) -> Vec<(String, String, f64, f64)> {
    let Some(first_data) = sheet
        .rows
        .iter()
        .position(|r| r.first().and_then(Cell::text).is_some() && r.get(1).and_then(Cell::number).is_some())
    else {
        return Vec::new();
    };
    let headers: Vec<&Vec<Cell>> = sheet.rows[..first_data]
        .iter()
        .filter(|r| r.iter().any(|c| c.text().is_some()))
        .collect();
    if headers.is_empty() {
        return Vec::new();
    }
    let width = sheet.rows.iter().map(Vec::len).max().unwrap_or(0);
    let groups = group_columns(&headers, width, 1);
    let mut out = Vec::new();
    for r in &sheet.rows[first_data..] {
        let Some(name) = r.first().and_then(Cell::text) else {
            continue;
        };
        for g in &groups {
            let num = |c: Option<usize>| c.and_then(|c| r.get(c)).and_then(Cell::number);
            if let (Some(m), Some(sd)) = (num(g.mean), num(g.sd)) {
                // The Schwartz sheet stores its SDs negative.
                out.push((name.to_string(), g.name.clone(), m, sd.abs()));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_statistics_are_read_with_their_groups() {
        assert_eq!(stat_of("FreeMean"), Some((Stat::Mean, "Free".into())));
        assert_eq!(stat_of("VerySlowSd"), Some((Stat::Sd, "VerySlow".into())));
        assert_eq!(stat_of("-1sd"), Some((Stat::Minus, String::new())));
        assert_eq!(stat_of("+1sd"), Some((Stat::Plus, String::new())));
        assert_eq!(stat_of("mean_minus_1sd"), Some((Stat::Minus, String::new())));
        assert_eq!(stat_of("Very Slow"), None);
    }

    #[test]
    fn a_wide_sheet_with_merged_group_headers_and_a_relabelled_block() {
        let text = "Moment,% Gait Cycle,Slow,,,Free,,\n\
                    ,,-1sd,mean,+1sd,-1sd,mean,+1sd\n\
                    Knee Ext/Flexion,0,1,2,3,4,5,6\n\
                    Knee Ext/Flexion,0.5,1,2,3,4,6,8\n\
                    Knee Ext/Flexion,1,1,2,3,4,5,6\n\
                    Knee Ext/Flexion,0,9,9,9,9,9,9\n\
                    Knee Ext/Flexion,1,9,9,9,9,9,9\n";
        let sheet = csv_sheet("w.csv", text).unwrap();
        let mut notes = Vec::new();
        let rows = wide_rows("w.csv", &sheet, &mut notes).unwrap();
        assert_eq!(rows.len(), 6, "two groups × three points; the second block skipped");
        assert!(
            notes[0].contains("row 6: a second block named 'Knee Ext/Flexion'"),
            "{notes:?}"
        );
        let free: Vec<&Row> = rows.iter().filter(|r| r.group == "Free").collect();
        assert_eq!(free[1].pct, 50.0);
        assert_eq!((free[1].lower, free[1].mean, free[1].upper), (4.0, 6.0, 8.0));
        assert_eq!(free[0].sheet.as_deref(), Some("joint_moments"));
        let e = wide_rows("x.csv", &csv_sheet("x.csv", "a,b\nc,d\n").unwrap(), &mut notes)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("expected the long layout"), "{e}");
    }
}
