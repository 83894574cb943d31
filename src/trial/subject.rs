//! The subject's values — mass, height, the measurements marker protocols need, Plug-in
//! Gait's static values — gathered from wherever labs keep them, each with where it came
//! from: the C3D (PROCESSING and SUBJECTS groups, under every name variant capture software
//! writes: data/subject/parameters.csv), a Vicon subject file beside the capture (`.mp`,
//! `.vsk`), the manifest, the command line, the TUI — and, when none gives one, an estimate
//! or a default, named as such.

use super::{Anthropometry, Side};
use crate::error::{Error, Result};
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where a subject value came from (report.json `subject_sources`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SubjectSource {
    C3d,
    Mp,
    Vsk,
    Manifest,
    Cli,
    Tui,
    /// Estimated by the named method.
    Estimated(String),
    /// The documented default (a value no source gives and none can be estimated from).
    Default,
}

impl SubjectSource {
    /// Whether the value was assumed rather than given.
    pub fn is_assumed(&self) -> bool {
        matches!(self, SubjectSource::Estimated(_) | SubjectSource::Default)
    }
}

impl std::fmt::Display for SubjectSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SubjectSource::C3d => f.write_str("c3d"),
            SubjectSource::Mp => f.write_str("mp"),
            SubjectSource::Vsk => f.write_str("vsk"),
            SubjectSource::Manifest => f.write_str("manifest"),
            SubjectSource::Cli => f.write_str("cli"),
            SubjectSource::Tui => f.write_str("tui"),
            SubjectSource::Estimated(m) => write!(f, "estimated:{m}"),
            SubjectSource::Default => f.write_str("default"),
        }
    }
}

impl Serialize for SubjectSource {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

/// One subject value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Key {
    MassKg,
    HeightM,
    LegLength(Side),
    KneeWidth(Side),
    AnkleWidth(Side),
    ElbowWidth(Side),
    AsisTrochanter(Side),
    InterAsis,
    MarkerDiameter,
    TibialTorsion(Side),
    ThighRotation(Side),
    ShankRotation(Side),
    StaticPlantarflexion(Side),
    StaticRotation(Side),
    FlatFoot,
}

impl Key {
    /// "mass_kg", "leg_length_m.right", …: the manifest's `[subject]` key (and side).
    pub fn name(self) -> String {
        let (base, side) = self.parts();
        match side {
            Some(s) => format!("{base}.{}", s.name()),
            None => base.to_string(),
        }
    }
    fn parts(self) -> (&'static str, Option<Side>) {
        match self {
            Key::MassKg => ("mass_kg", None),
            Key::HeightM => ("height_m", None),
            Key::LegLength(s) => ("leg_length_m", Some(s)),
            Key::KneeWidth(s) => ("knee_width_m", Some(s)),
            Key::AnkleWidth(s) => ("ankle_width_m", Some(s)),
            Key::ElbowWidth(s) => ("elbow_width_m", Some(s)),
            Key::AsisTrochanter(s) => ("asis_trochanter_m", Some(s)),
            Key::InterAsis => ("inter_asis_m", None),
            Key::MarkerDiameter => ("marker_diameter_m", None),
            Key::TibialTorsion(s) => ("tibial_torsion_rad", Some(s)),
            Key::ThighRotation(s) => ("thigh_rotation_rad", Some(s)),
            Key::ShankRotation(s) => ("shank_rotation_rad", Some(s)),
            Key::StaticPlantarflexion(s) => ("static_plantarflexion_rad", Some(s)),
            Key::StaticRotation(s) => ("static_rotation_rad", Some(s)),
            Key::FlatFoot => ("flat_foot", None),
        }
    }
    /// The key of `base` (a parameters.csv value) on `side`.
    fn of(base: &str, side: Option<Side>) -> Option<Key> {
        let s = side.unwrap_or(Side::Right);
        Some(match base {
            "mass_kg" => Key::MassKg,
            "height_m" => Key::HeightM,
            "leg_length_m" => Key::LegLength(s),
            "knee_width_m" => Key::KneeWidth(s),
            "ankle_width_m" => Key::AnkleWidth(s),
            "elbow_width_m" => Key::ElbowWidth(s),
            "asis_trochanter_m" => Key::AsisTrochanter(s),
            "inter_asis_m" => Key::InterAsis,
            "marker_diameter_m" => Key::MarkerDiameter,
            "tibial_torsion_rad" => Key::TibialTorsion(s),
            "thigh_rotation_rad" => Key::ThighRotation(s),
            "shank_rotation_rad" => Key::ShankRotation(s),
            "static_plantarflexion_rad" => Key::StaticPlantarflexion(s),
            "static_rotation_rad" => Key::StaticRotation(s),
            "flat_foot" => Key::FlatFoot,
            _ => return None,
        })
    }
    /// A subject measurement marker protocols read (the ones worth estimating).
    pub fn is_measurement(self) -> bool {
        matches!(
            self,
            Key::LegLength(_) | Key::KneeWidth(_) | Key::AnkleWidth(_) | Key::ElbowWidth(_) | Key::MarkerDiameter
        )
    }
    /// Its value in `s`.
    pub fn get(self, s: &super::Subject) -> Option<f64> {
        let a = &s.anthropometry;
        let i = |side: Side| side.index();
        match self {
            Key::MassKg => s.mass_kg,
            Key::HeightM => s.height_m,
            Key::LegLength(d) => a.leg_length_m[i(d)],
            Key::KneeWidth(d) => a.knee_width_m[i(d)],
            Key::AnkleWidth(d) => a.ankle_width_m[i(d)],
            Key::ElbowWidth(d) => a.elbow_width_m[i(d)],
            Key::AsisTrochanter(d) => a.asis_trochanter_m[i(d)],
            Key::InterAsis => a.inter_asis_m,
            Key::MarkerDiameter => a.marker_diameter_m,
            Key::TibialTorsion(d) => a.tibial_torsion_rad[i(d)],
            Key::ThighRotation(d) => a.thigh_rotation_rad[i(d)],
            Key::ShankRotation(d) => a.shank_rotation_rad[i(d)],
            Key::StaticPlantarflexion(d) => a.vendor_foot_offsets_rad[i(d)].map(|v| v[0]),
            Key::StaticRotation(d) => a.vendor_foot_offsets_rad[i(d)].map(|v| v[1]),
            Key::FlatFoot => a.flat_foot.map(|b| if b { 1.0 } else { 0.0 }),
        }
    }
    /// Set it in `s`.
    pub fn set(self, s: &mut super::Subject, v: f64) {
        let a = &mut s.anthropometry;
        match self {
            Key::MassKg => s.mass_kg = Some(v),
            Key::HeightM => s.height_m = Some(v),
            Key::LegLength(d) => a.leg_length_m[d.index()] = Some(v),
            Key::KneeWidth(d) => a.knee_width_m[d.index()] = Some(v),
            Key::AnkleWidth(d) => a.ankle_width_m[d.index()] = Some(v),
            Key::ElbowWidth(d) => a.elbow_width_m[d.index()] = Some(v),
            Key::AsisTrochanter(d) => a.asis_trochanter_m[d.index()] = Some(v),
            Key::InterAsis => a.inter_asis_m = Some(v),
            Key::MarkerDiameter => a.marker_diameter_m = Some(v),
            Key::TibialTorsion(d) => a.tibial_torsion_rad[d.index()] = Some(v),
            Key::ThighRotation(d) => a.thigh_rotation_rad[d.index()] = Some(v),
            Key::ShankRotation(d) => a.shank_rotation_rad[d.index()] = Some(v),
            Key::StaticPlantarflexion(d) => a.vendor_foot_offsets_rad[d.index()].get_or_insert([0.0, 0.0])[0] = v,
            Key::StaticRotation(d) => a.vendor_foot_offsets_rad[d.index()].get_or_insert([0.0, 0.0])[1] = v,
            Key::FlatFoot => a.flat_foot = Some(v != 0.0),
        }
    }
    /// The range a value must lie in (SI), and what it is, for messages.
    pub fn valid(self, v: f64) -> std::result::Result<(), String> {
        let (lo, hi, what) = match self {
            Key::MassKg => (1.0, 500.0, "kg"),
            Key::HeightM => (0.5, 2.6, "m"),
            Key::LegLength(_) => (0.3, 1.4, "m"),
            Key::KneeWidth(_) | Key::AnkleWidth(_) | Key::ElbowWidth(_) => (0.02, 0.3, "m"),
            Key::AsisTrochanter(_) => (0.0, 0.3, "m"),
            Key::InterAsis => (0.1, 0.5, "m"),
            Key::MarkerDiameter => (0.002, 0.05, "m"),
            Key::TibialTorsion(_)
            | Key::ThighRotation(_)
            | Key::ShankRotation(_)
            | Key::StaticPlantarflexion(_)
            | Key::StaticRotation(_) => (-std::f64::consts::PI, std::f64::consts::PI, "rad"),
            Key::FlatFoot => (0.0, 1.0, "(0 or 1)"),
        };
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            // 1e-300 as such, not as 300 digits.
            let shown = if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
                format!("{v:e}")
            } else {
                format!("{v}")
            };
            Err(format!("{} = {shown}: expected {lo}–{hi} {what}", self.name()))
        }
    }
    /// Every key, in report order.
    pub fn all() -> Vec<Key> {
        let mut out = vec![Key::MassKg, Key::HeightM];
        for side in [Side::Right, Side::Left] {
            out.extend([
                Key::LegLength(side),
                Key::KneeWidth(side),
                Key::AnkleWidth(side),
                Key::ElbowWidth(side),
                Key::AsisTrochanter(side),
                Key::TibialTorsion(side),
                Key::ThighRotation(side),
                Key::ShankRotation(side),
                Key::StaticPlantarflexion(side),
                Key::StaticRotation(side),
            ]);
        }
        out.extend([Key::InterAsis, Key::MarkerDiameter, Key::FlatFoot]);
        out
    }
}

/// The unit a file stores a parameter in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unit {
    Length,
    Mass,
    Height,
    Angle,
    Flag,
}

/// Which convention a file's angles follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnit {
    /// A C3D's PROCESSING group (Nexus writes radians).
    Radians,
    /// A Vicon subject file (.mp, .vsk: the degrees Nexus shows).
    Degrees,
}

/// data/subject/parameters.csv: normalised name → (value, side, unit).
struct NameTable(Vec<(String, String, Option<Option<Side>>, Unit)>);

fn squash(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_lowercase()
}

impl NameTable {
    fn load(files: &crate::data::Files) -> Result<NameTable> {
        let (path, text) = files.read("subject/parameters.csv")?;
        let mut out = Vec::new();
        let mut r = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .from_reader(text.as_bytes());
        for (i, rec) in r.records().enumerate() {
            let rec = rec.map_err(|e| Error::format(&path, format!("row {}", i + 1), e.to_string()))?;
            let get = |k: usize| rec.get(k).unwrap_or("").trim().to_string();
            let side = match get(2).as_str() {
                "right" => Some(Some(Side::Right)),
                "left" => Some(Some(Side::Left)),
                "both" => None,
                _ => Some(None),
            };
            let unit = match get(3).as_str() {
                "length" => Unit::Length,
                "mass" => Unit::Mass,
                "height" => Unit::Height,
                "angle" => Unit::Angle,
                "flag" => Unit::Flag,
                u => {
                    return Err(Error::format(
                        &path,
                        format!("row {}", i + 1),
                        format!("unknown unit '{u}'"),
                    ));
                }
            };
            out.push((squash(&get(0)), get(1), side, unit));
        }
        Ok(NameTable(out))
    }
    /// The keys and SI values a parameter `name` = `v` gives (two for a "both" length).
    fn values(&self, name: &str, v: f64, angles: AngleUnit) -> Vec<(Key, f64)> {
        let n = squash(name);
        let Some((_, base, side, unit)) = self.0.iter().find(|r| r.0 == n) else {
            return Vec::new();
        };
        let si = match unit {
            // Vicon stores 0 for "not given".
            Unit::Length | Unit::Mass | Unit::Height if !(v > 0.0) => return Vec::new(),
            Unit::Length => v * 1e-3,
            Unit::Mass => v,
            Unit::Height if v > 3.0 => v * 1e-3,
            Unit::Height => v,
            Unit::Angle if angles == AngleUnit::Degrees => v.to_radians(),
            Unit::Angle => v,
            Unit::Flag => f64::from(u8::from(v != 0.0)),
        };
        if !si.is_finite() {
            return Vec::new();
        }
        let sides: Vec<Option<Side>> = match side {
            Some(s) => vec![*s],
            None => vec![Some(Side::Right), Some(Side::Left)],
        };
        sides
            .into_iter()
            .filter_map(|s| Key::of(base, s).map(|k| (k, si)))
            .collect()
    }
}

/// Subject values of named parameters (a C3D group's, a subject file's), in SI.
pub fn values_of(files: &crate::data::Files, params: &[(String, f64)], angles: AngleUnit) -> Result<Vec<(Key, f64)>> {
    let table = NameTable::load(files)?;
    Ok(params.iter().flat_map(|(n, v)| table.values(n, *v, angles)).collect())
}

/// A Vicon `.mp` file: `$Name = value` lines (other lines, comments and text values skipped).
pub fn read_mp(path: &Path) -> Result<Vec<(String, f64)>> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_TEXT_BYTES)?;
    Ok(text
        .lines()
        .filter_map(|l| {
            let l = l.trim().strip_prefix('$')?;
            let (name, value) = l.split_once('=')?;
            let v: f64 = value.trim().trim_end_matches(';').trim().parse().ok()?;
            Some((name.trim().to_string(), v))
        })
        .collect())
}

/// A Vicon `.vsk` file: its `<Parameter NAME="…" VALUE="…"/>` elements.
pub fn read_vsk(path: &Path) -> Result<Vec<(String, f64)>> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_TEXT_BYTES)?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| Error::format(path, "XML", e.to_string()))?;
    Ok(doc
        .descendants()
        .filter(|n| n.has_tag_name("Parameter"))
        .filter_map(|n| {
            let name = n.attribute("NAME").or_else(|| n.attribute("Name"))?;
            let v: f64 = n
                .attribute("VALUE")
                .or_else(|| n.attribute("Value"))?
                .trim()
                .parse()
                .ok()?;
            Some((name.to_string(), v))
        })
        .collect())
}

/// The Vicon subject file beside `capture` for `subject` (its stem the subject's name, case
/// ignored; a .vsk before a .mp), else the only one there.
pub fn subject_file_beside(capture: &Path, subject: Option<&str>) -> Option<(PathBuf, SubjectSource)> {
    let dir = capture
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut found: Vec<(PathBuf, SubjectSource)> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter_map(|p| {
            let ext = p.extension()?.to_string_lossy().to_ascii_lowercase();
            match ext.as_str() {
                "vsk" => Some((p, SubjectSource::Vsk)),
                "mp" => Some((p, SubjectSource::Mp)),
                _ => None,
            }
        })
        .collect();
    found.sort_by_key(|(p, s)| (*s != SubjectSource::Vsk, p.clone()));
    let stem = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().to_ascii_lowercase());
    if let Some(name) = subject
        && let Some(f) = found
            .iter()
            .find(|(p, _)| stem(p).as_deref() == Some(&name.to_ascii_lowercase()))
    {
        return Some(f.clone());
    }
    let distinct: std::collections::BTreeSet<Option<String>> = found.iter().map(|(p, _)| stem(p)).collect();
    if distinct.len() == 1 {
        return found.into_iter().next();
    }
    None
}

/// Where each subject value came from, by key name.
pub type Sources = BTreeMap<String, SubjectSource>;

/// Set `values` in `subject` (later sources override earlier ones), recording `source`;
/// a value out of range is refused, naming it and where it came from.
pub fn apply(subject: &mut super::Subject, values: &[(Key, f64)], source: SubjectSource, origin: &Path) -> Result<()> {
    for &(k, v) in values {
        k.valid(v).map_err(|e| {
            let place = match source {
                SubjectSource::Manifest => format!("key subject.{}", k.name()),
                _ => format!("subject ({source})"),
            };
            Error::format(origin, place, e)
        })?;
        k.set(subject, v);
        subject.sources.insert(k.name(), source.clone());
    }
    Ok(())
}

/// The values an anthropometry holds, as keys.
pub fn values_in(a: &Anthropometry) -> Vec<(Key, f64)> {
    let s = super::Subject {
        mass_kg: None,
        height_m: None,
        source: String::new(),
        anthropometry: *a,
        sources: Sources::new(),
    };
    Key::all()
        .into_iter()
        .filter(|k| !matches!(k, Key::MassKg | Key::HeightM))
        .filter_map(|k| k.get(&s).map(|v| (k, v)))
        .collect()
}

/// A subject value as people write it: lengths in mm, masses in kg, angles in degrees.
pub fn shown(key: Key, value: f64) -> String {
    let name = key.name();
    let base = name.split('.').next().unwrap_or(&name);
    if base.ends_with("_m") {
        format!("{:.1} mm", value * 1e3)
    } else if base.ends_with("_kg") {
        format!("{value:.1} kg")
    } else if base.ends_with("_rad") {
        format!("{:.1}°", value.to_degrees())
    } else {
        format!("{value}")
    }
}

/// The warning of an assumed subject value: what, how, and the places to give it.
pub fn assumed_message(key: Key, value: f64, source: &SubjectSource, how: &str) -> String {
    let name = key.name();
    let base = name.split('.').next().unwrap_or(&name).to_string();
    format!(
        "{name} = {} assumed ({source}: {how}) — give [subject] {base} in the manifest, --{} on the command line or in the TUI's subject pane, or the value in the C3D PROCESSING group / a .mp or .vsk subject file",
        shown(key, value),
        base.trim_end_matches("_m").trim_end_matches("_kg").replace('_', "-")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_variant_reads_and_vicon_zeros_are_not_values() {
        let f = crate::data::Files::embedded();
        let v = values_of(
            &f,
            &[
                ("MARKER DIAMETER".into(), 14.0),
                ("Bodymass".into(), 72.5),
                ("LEFT LEG LENGTH".into(), 860.0),
                ("RKneeWidth".into(), 0.0),
                ("LeftTibialTorsion".into(), 10.0),
                ("Height".into(), 1.72),
                ("LEFT FOOT FLAT".into(), 1.0),
            ],
            AngleUnit::Degrees,
        )
        .unwrap();
        let get = |k: Key| v.iter().find(|(x, _)| *x == k).map(|(_, v)| *v);
        assert_eq!(get(Key::MarkerDiameter), Some(0.014));
        assert_eq!(get(Key::MassKg), Some(72.5));
        assert_eq!(get(Key::LegLength(Side::Left)), Some(0.86));
        assert_eq!(get(Key::KneeWidth(Side::Right)), None, "0 is Vicon's 'not given'");
        assert!((get(Key::TibialTorsion(Side::Left)).unwrap() - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!(get(Key::HeightM), Some(1.72));
        assert_eq!(get(Key::FlatFoot), Some(1.0));
    }

    #[test]
    fn mp_and_vsk_files_read() {
        let dir = std::env::temp_dir().join(format!("gaitlab-subject-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("Ann.mp"),
            "$Bodymass = 61.5\n$LeftLegLength = 845\n$Name = Ann\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("Bob.vsk"),
            r#"<KinematicModel><Parameters><Parameter NAME="MarkerDiameter" VALUE="16" PRIOR="14"/><Parameter NAME="RightKneeWidth" VALUE="101.5"/></Parameters></KinematicModel>"#,
        )
        .unwrap();
        let mp = read_mp(&dir.join("Ann.mp")).unwrap();
        assert_eq!(
            mp,
            vec![("Bodymass".to_string(), 61.5), ("LeftLegLength".to_string(), 845.0)]
        );
        let vsk = read_vsk(&dir.join("Bob.vsk")).unwrap();
        assert_eq!(vsk[0], ("MarkerDiameter".to_string(), 16.0));
        let capture = dir.join("walk.c3d");
        assert_eq!(
            subject_file_beside(&capture, Some("ann")).map(|f| f.1),
            Some(SubjectSource::Mp)
        );
        assert_eq!(
            subject_file_beside(&capture, Some("BOB")).map(|f| f.1),
            Some(SubjectSource::Vsk)
        );
        // Two subjects' files and no name: neither is taken.
        assert!(subject_file_beside(&capture, None).is_none());
        std::fs::remove_dir_all(&dir).ok();
    }
}
