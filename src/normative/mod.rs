//! Normative bands (`--normative FILE`): mean ± SD curves over the gait cycle from a
//! published reference population, in the clinical convention of the session panel
//! (data/session/clinical_panel.csv).
//!
//! The file is a CSV with a header (docs/formats.md, "Normative bands"):
//! - `variable`: a panel variable (`knee_flexion`, `hip_sagittal`, `ankle_power`, …) or a
//!   name data/session/normative_names.csv maps (Schwartz 2008, Pinzone 2014, Plug-in Gait);
//! - the cycle: `cycle_fraction` or `gait_cycle_fraction` (0–1), or `cycle_pct` (0–100);
//! - `mean` and either `sd` or `mean_minus_1sd` and `mean_plus_1sd`;
//! - optional `sheet` or `table` (joint_angles, joint_moments, joint_powers, or the sheet
//!   names "Joint Rotations", "Joint Moments", "Joint Power") where a name is ambiguous;
//! - optional group columns (`group`, `speed`, `centre`): with several groups, `group`
//!   chooses one (default "Free" when there is one, else the first).
//!
//! Variables it cannot place (EMG, ground reactions, trunk) are skipped and listed.

mod workbook;

use crate::cycles::TableKind;
use crate::error::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One variable of the clinical panel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PanelVariable {
    pub table: TableKind,
    /// The column without its side token (`knee_flexion`).
    pub variable: String,
    /// pelvis, hip, knee, ankle.
    pub row: String,
    /// sagittal, frontal, transverse, total.
    pub plane: String,
    pub title: String,
    /// gaitlab value × sign = clinical value, per side [right, left].
    pub sign: [f64; 2],
}

/// The clinical panel's variables (data/session/clinical_panel.csv).
pub fn panel_variables() -> Result<Vec<PanelVariable>> {
    let (path, text) = crate::data::Data::process().files.read("session/clinical_panel.csv")?;
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let mut out = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
        let bad = |what: &str| Error::Trial(format!("{} line {}: {what}", path.display(), i + 2));
        let table = table_kind(rec.get(0).unwrap_or("")).ok_or_else(|| bad("unknown table"))?;
        let num = |k: usize| -> Result<f64> {
            rec.get(k)
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| bad("sign must be 1 or -1"))
        };
        out.push(PanelVariable {
            table,
            variable: rec.get(1).unwrap_or("").to_string(),
            row: rec.get(2).unwrap_or("").to_string(),
            plane: rec.get(3).unwrap_or("").to_string(),
            title: rec.get(4).unwrap_or("").to_string(),
            sign: [num(5)?, num(6)?],
        });
    }
    Ok(out)
}

/// "joint_angles" or a normative sheet name → the table.
pub(crate) fn table_kind(s: &str) -> Option<TableKind> {
    match s.trim().to_ascii_lowercase().as_str() {
        "joint_angles" | "angles" | "joint rotations" => Some(TableKind::JointAngles),
        "joint_moments" | "moments" | "joint moments" => Some(TableKind::JointMoments),
        "joint_powers" | "powers" | "joint power" | "joint powers" => Some(TableKind::JointPowers),
        "activations" | "muscle activations" => Some(TableKind::Activations),
        _ => None,
    }
}

/// One normative band: per cycle point (%), the lower, mean and upper value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Band {
    pub table: TableKind,
    pub variable: String,
    pub pct: Vec<f64>,
    pub lower: Vec<f64>,
    pub mean: Vec<f64>,
    pub upper: Vec<f64>,
}

/// A normative file as read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Normative {
    pub source: PathBuf,
    /// The group used, when the file has several.
    pub group: Option<String>,
    pub bands: Vec<Band>,
    /// Spatiotemporal parameters of the group (from a workbook's cycle-events or
    /// temporal-spatial sheet), in gaitlab's units (`stance_pct` in %).
    pub parameters: Vec<ParameterNorm>,
    /// What was skipped or chosen, for the user.
    pub notes: Vec<String>,
}

impl Normative {
    /// The band of a panel variable.
    pub fn band(&self, table: TableKind, variable: &str) -> Option<&Band> {
        self.bands.iter().find(|b| b.table == table && b.variable == variable)
    }
}

/// A normative spatiotemporal parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterNorm {
    /// gaitlab's name (spatiotemporal.csv's column).
    pub parameter: String,
    pub mean: f64,
    pub sd: f64,
    /// The sheet's name for it.
    pub source_name: String,
}

impl Normative {
    /// A spatiotemporal parameter's norm.
    pub fn parameter(&self, name: &str) -> Option<&ParameterNorm> {
        self.parameters.iter().find(|p| p.parameter == name)
    }
}

/// Names of data/session/normative_parameters.csv → gaitlab's parameters; fractions of the
/// cycle become %.
fn parameter_norms(rows: &[(String, String, f64, f64)], group: Option<&str>) -> Result<Vec<ParameterNorm>> {
    let (path, text) = crate::data::Data::process()
        .files
        .read("session/normative_parameters.csv")?;
    let squash = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ").to_ascii_lowercase();
    let mut map = Vec::new();
    for rec in csv::Reader::from_reader(text.as_bytes()).records() {
        let rec = rec.map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
        map.push((squash(rec.get(0).unwrap_or("")), rec.get(1).unwrap_or("").to_string()));
    }
    let mut out: Vec<ParameterNorm> = Vec::new();
    for (name, g, mean, sd) in rows {
        if group.is_some_and(|want| !same_group(g, want)) {
            continue;
        }
        let Some((_, param)) = map.iter().find(|(n, _)| *n == squash(name)) else {
            continue;
        };
        if out.iter().any(|p| &p.parameter == param) {
            continue;
        }
        let scale = if param.ends_with("_pct") && mean.abs() <= 1.0 {
            100.0
        } else {
            1.0
        };
        out.push(ParameterNorm {
            parameter: param.clone(),
            mean: mean * scale,
            sd: sd * scale,
            source_name: name.clone(),
        });
    }
    Ok(out)
}

/// Largest normative file read (bytes).
pub const MAX_NORMATIVE_BYTES: u64 = 64 << 20;

const GROUP_COLUMNS: [&str; 3] = ["group", "speed", "centre"];

/// Read a normative file (CSV text in the long or the wide layout, or a .xlsx/.xls/.ods
/// workbook); `group` chooses among the file's groups.
pub fn load(path: &Path, group: Option<&str>) -> Result<Normative> {
    // The published sets are well under a megabyte; a bound keeps a wrong file (or a zip
    // bomb posing as a workbook) from exhausting memory.
    let bytes = crate::io::read_limited(path, MAX_NORMATIVE_BYTES)?;
    if !workbook::is_workbook(&bytes) {
        let text = String::from_utf8(bytes).map_err(|e| {
            Error::format(
                path,
                format!("byte {}", e.utf8_error().valid_up_to()),
                "neither UTF-8 text (a CSV) nor a .xlsx/.xls/.ods workbook",
            )
        })?;
        return parse(path, &text, group);
    }
    let name = path.display().to_string();
    let mut notes = Vec::new();
    let mut rows = Vec::new();
    let mut parameters = Vec::new();
    for sheet in workbook::read_workbook(&name, bytes)? {
        let sheet_name = sheet.name.clone().unwrap_or_default();
        if sheet.rows.iter().all(|r| r.iter().all(|c| *c == workbook::Cell::Empty)) {
            continue;
        }
        let lower = sheet_name.to_ascii_lowercase();
        if lower.contains("event") || lower.contains("temporal spatial") || lower.contains("spatiotemporal") {
            let p = workbook::parameter_rows(&sheet);
            if p.is_empty() {
                notes.push(format!("{name}, sheet '{sheet_name}': no parameter rows read; skipped"));
            }
            parameters.extend(p);
            continue;
        }
        let got = if workbook::is_long(&sheet) {
            read_rows(&format!("{name}, sheet '{sheet_name}'"), &workbook::as_csv_text(&sheet))
        } else {
            workbook::wide_rows(&name, &sheet, &mut notes)
        };
        match got {
            Ok(r) if r.iter().all(|r| r.sheet.is_none()) && !workbook::is_long(&sheet) => notes.push(format!(
                "{name}, sheet '{sheet_name}': not a joint angle, moment or power sheet; skipped"
            )),
            Ok(r) => rows.extend(r),
            Err(e) => notes.push(format!("sheet '{sheet_name}' skipped: {e}")),
        }
    }
    if rows.is_empty() {
        return Err(Error::Trial(format!(
            "{name}: no sheet could be read ({}); {}",
            notes.join("; "),
            workbook::LAYOUTS
        )));
    }
    let mut n = build(path, rows, group, notes)?;
    n.parameters = parameter_norms(&parameters, n.group.as_deref())?;
    Ok(n)
}

/// Parse normative CSV text, in the long or the wide layout (see the module documentation).
pub fn parse(path: &Path, text: &str, group: Option<&str>) -> Result<Normative> {
    let name = path.display().to_string();
    let mut notes = Vec::new();
    let sheet = workbook::csv_sheet(&name, text)?;
    let rows = if workbook::is_long(&sheet) {
        read_rows(&name, text)?
    } else {
        workbook::wide_rows(&name, &sheet, &mut notes)?
    };
    build(path, rows, group, notes)
}

/// The bands of the rows of the group chosen.
fn build(path: &Path, rows: Vec<Row>, group: Option<&str>, mut notes: Vec<String>) -> Result<Normative> {
    let name = path.display().to_string();
    let chosen = choose_group(&name, &rows, group, &mut notes)?;
    let names = name_table()?;
    let panel = panel_variables()?;
    let mut bands: Vec<Band> = Vec::new();
    let mut skipped: Vec<String> = Vec::new();
    for r in rows {
        if chosen.as_ref().is_some_and(|c| *c != r.group) {
            continue;
        }
        let Some((table, v)) = resolve(r.sheet.as_deref(), &r.variable, &names, &panel) else {
            let what = match &r.sheet {
                Some(s) => format!("{s}/{}", r.variable),
                None => r.variable.clone(),
            };
            if !skipped.contains(&what) {
                skipped.push(what);
            }
            continue;
        };
        let i = match bands.iter().position(|b| b.table == table && b.variable == v) {
            Some(i) => i,
            None => {
                bands.push(Band {
                    table,
                    variable: v,
                    pct: Vec::new(),
                    lower: Vec::new(),
                    mean: Vec::new(),
                    upper: Vec::new(),
                });
                bands.len() - 1
            }
        };
        let b = &mut bands[i];
        b.pct.push(r.pct);
        b.mean.push(r.mean);
        b.lower.push(r.lower.min(r.upper));
        b.upper.push(r.upper.max(r.lower));
    }
    for b in &mut bands {
        let mut idx: Vec<usize> = (0..b.pct.len()).collect();
        idx.sort_by(|&i, &j| b.pct[i].total_cmp(&b.pct[j]));
        let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        (b.pct, b.mean, b.lower, b.upper) = (pick(&b.pct), pick(&b.mean), pick(&b.lower), pick(&b.upper));
    }
    if !skipped.is_empty() {
        notes.push(format!(
            "{name}: {} variable(s) not on the clinical panel, skipped: {}",
            skipped.len(),
            skipped.join(", ")
        ));
    }
    if bands.is_empty() {
        return Err(Error::Trial(format!(
            "{name}: no variable of the clinical panel found (see data/session/clinical_panel.csv and normative_names.csv)"
        )));
    }
    Ok(Normative {
        source: path.to_path_buf(),
        group: chosen,
        bands,
        parameters: Vec::new(),
        notes,
    })
}

/// One row of a normative table: a variable's mean and ±1 SD bounds at a point of the cycle.
pub(crate) struct Row {
    sheet: Option<String>,
    variable: String,
    group: String,
    pct: f64,
    mean: f64,
    lower: f64,
    upper: f64,
}

/// The rows of a long-layout normative CSV (a `variable`, a cycle column, the mean and a
/// spread, optional table and group columns).
fn read_rows(name: &str, text: &str) -> Result<Vec<Row>> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = r
        .headers()
        .map_err(|e| Error::Trial(format!("{name}: {e}")))?
        .iter()
        .map(|s| s.trim().to_ascii_lowercase())
        .collect();
    let col = |n: &str| header.iter().position(|h| h == n);
    let need =
        |n: &str| col(n).ok_or_else(|| Error::Trial(format!("{name}: no `{n}` column (header: {})", header.join(","))));
    let variable = need("variable")?;
    let (cycle, scale) = match (col("cycle_fraction").or(col("gait_cycle_fraction")), col("cycle_pct")) {
        (Some(c), _) => (c, 100.0),
        (None, Some(c)) => (c, 1.0),
        _ => {
            return Err(Error::Trial(format!(
                "{name}: no cycle column: expected cycle_fraction, gait_cycle_fraction (0–1) or cycle_pct (0–100)"
            )));
        }
    };
    let mean = need("mean")?;
    let spread = match (col("sd"), col("mean_minus_1sd"), col("mean_plus_1sd")) {
        (Some(sd), _, _) => Spread::Sd(sd),
        (None, Some(lo), Some(hi)) => Spread::Bounds(lo, hi),
        _ => {
            return Err(Error::Trial(format!(
                "{name}: no spread: expected an `sd` column, or `mean_minus_1sd` and `mean_plus_1sd`"
            )));
        }
    };
    let sheet = col("table").or(col("sheet"));
    let groups: Vec<usize> = GROUP_COLUMNS.iter().filter_map(|g| col(g)).collect();
    let mut rows = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| Error::Trial(format!("{name} line {line}: {e}")))?;
        let num = |c: usize, what: &str| -> Result<f64> {
            let cell = rec.get(c).unwrap_or("").trim();
            cell.parse::<f64>().map_err(|_| {
                Error::Trial(format!(
                    "{name} line {line}, column {}: '{cell}' is not a number ({what})",
                    header[c]
                ))
            })
        };
        let pct = num(cycle, "cycle")? * scale;
        if !(-1e-6..=100.0 + 1e-6).contains(&pct) {
            return Err(Error::Trial(format!(
                "{name} line {line}: cycle {pct} % lies outside 0–100 % (a fraction column must hold 0–1)"
            )));
        }
        let m = num(mean, "mean")?;
        let (lower, upper) = match spread {
            Spread::Sd(c) => {
                let sd = num(c, "sd")?.abs();
                (m - sd, m + sd)
            }
            Spread::Bounds(a, b) => (num(a, "mean − 1 SD")?, num(b, "mean + 1 SD")?),
        };
        let g: Vec<String> = groups
            .iter()
            .map(|&c| rec.get(c).unwrap_or("").trim().to_string())
            .collect();
        rows.push(Row {
            sheet: sheet.map(|c| rec.get(c).unwrap_or("").trim().to_string()),
            variable: rec.get(variable).unwrap_or("").trim().to_string(),
            group: g.join("/"),
            pct,
            mean: m,
            lower,
            upper,
        });
    }
    Ok(rows)
}

/// The group used when the file holds several: the one asked for, else "free" speed (or the
/// first), said in a note.
fn choose_group(name: &str, rows: &[Row], group: Option<&str>, notes: &mut Vec<String>) -> Result<Option<String>> {
    let mut seen_groups: Vec<String> = Vec::new();
    for r in rows {
        if !seen_groups.contains(&r.group) {
            seen_groups.push(r.group.clone());
        }
    }
    if seen_groups.len() <= 1 {
        return Ok(None);
    }
    let pick = match group {
        Some(g) => seen_groups
            .iter()
            .find(|s| s.split('/').any(|p| same_group(p, g)) || same_group(s, g))
            .cloned()
            .ok_or_else(|| {
                Error::Trial(format!(
                    "{name}: no group '{g}'; the file has {}",
                    seen_groups.join(", ")
                ))
            })?,
        None => {
            let p = seen_groups
                .iter()
                .find(|s| s.split('/').any(|p| p.eq_ignore_ascii_case("free")))
                .unwrap_or(&seen_groups[0])
                .clone();
            notes.push(format!(
                "{name}: groups {}; '{p}' used (--normative-group chooses)",
                seen_groups.join(", ")
            ));
            p
        }
    };
    Ok(Some(pick))
}

/// Group names compare without case and spaces ("Very Slow" is "VerySlow").
fn same_group(a: &str, b: &str) -> bool {
    let squash = |s: &str| {
        s.chars()
            .filter(|c| !c.is_whitespace())
            .collect::<String>()
            .to_ascii_lowercase()
    };
    squash(a) == squash(b)
}

enum Spread {
    Sd(usize),
    Bounds(usize, usize),
}

/// (sheet, name) → (table, variable) of data/session/normative_names.csv.
fn name_table() -> Result<Vec<(String, String, TableKind, String)>> {
    let (path, text) = crate::data::Data::process().files.read("session/normative_names.csv")?;
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let mut out = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
        let t = table_kind(rec.get(2).unwrap_or(""))
            .ok_or_else(|| Error::Trial(format!("{} line {}: unknown table", path.display(), i + 2)))?;
        out.push((
            rec.get(0).unwrap_or("").to_string(),
            rec.get(1).unwrap_or("").to_string(),
            t,
            rec.get(3).unwrap_or("").to_string(),
        ));
    }
    Ok(out)
}

fn resolve(
    sheet: Option<&str>,
    var: &str,
    names: &[(String, String, TableKind, String)],
    panel: &[PanelVariable],
) -> Option<(TableKind, String)> {
    let table = sheet.and_then(table_kind);
    // A panel variable named directly.
    let direct: Vec<&PanelVariable> = panel
        .iter()
        .filter(|p| p.variable == var && table.is_none_or(|t| t == p.table))
        .collect();
    if direct.len() == 1 {
        return Some((direct[0].table, direct[0].variable.clone()));
    }
    names
        .iter()
        .find(|(s, n, t, _)| {
            n.eq_ignore_ascii_case(var) && sheet.is_none_or(|sh| s.eq_ignore_ascii_case(sh) || table == Some(*t))
        })
        .map(|(_, _, t, v)| (*t, v.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_layouts_and_groups_are_read() {
        let text = "sheet,variable,gait_cycle_fraction,speed,mean_minus_1sd,mean,mean_plus_1sd\n\
                    Joint Rotations,Knee Flex/Extension,0.0,Slow,0,5,10\n\
                    Joint Rotations,Knee Flex/Extension,0.5,Slow,1,6,11\n\
                    Joint Rotations,Knee Flex/Extension,0.0,Free,2,7,12\n\
                    Joint Rotations,Knee Flex/Extension,0.5,Free,3,8,13\n\
                    EMG,Rectus Femoris,0.0,Free,0,1,2\n\
                    Joint Moments,Ankle Dorsi/Plantarflexion,0.0,Free,-0.1,0,0.1\n";
        let n = parse(Path::new("s.csv"), text, None).unwrap();
        assert_eq!(n.group.as_deref(), Some("Free"));
        let k = n.band(TableKind::JointAngles, "knee_flexion").unwrap();
        assert_eq!((k.pct.clone(), k.mean.clone()), (vec![0.0, 50.0], vec![7.0, 8.0]));
        // The same name in another sheet is another variable.
        assert!(n.band(TableKind::JointMoments, "ankle_sagittal").is_some());
        assert!(n.notes.iter().any(|s| s.contains("EMG/Rectus Femoris")));
        let slow = parse(Path::new("s.csv"), text, Some("slow")).unwrap();
        assert_eq!(
            slow.band(TableKind::JointAngles, "knee_flexion").unwrap().lower,
            vec![0.0, 1.0]
        );
        let e = parse(Path::new("s.csv"), text, Some("fastest"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no group 'fastest'"), "{e}");
        // gaitlab's own layout: panel names, % and SD.
        let own = "variable,cycle_pct,mean,sd\nknee_flexion,0,5,2\nknee_flexion,100,6,2\nhip_power,0,0.1,0.05\n";
        let n = parse(Path::new("o.csv"), own, None).unwrap();
        assert_eq!(
            n.band(TableKind::JointAngles, "knee_flexion").unwrap().upper,
            vec![7.0, 8.0]
        );
        assert!(n.band(TableKind::JointPowers, "hip_power").is_some());
        // Bad input names the line and column.
        let bad = "variable,cycle_pct,mean,sd\nknee_flexion,0,five,2\n";
        let e = parse(Path::new("b.csv"), bad, None).unwrap_err().to_string();
        assert!(e.contains("line 2, column mean: 'five'"), "{e}");
        let e = parse(Path::new("b.csv"), "variable,mean\n", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no cycle column"), "{e}");
    }
}
