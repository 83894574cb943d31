//! The subject fields of the settings pane: mass, height, marker diameter, leg lengths and
//! widths typed in the TUI, validated as the loader validates them (their source is `tui`),
//! given to the loader when the trial is (re)read, and written into the trial's manifest on
//! request (`w`, [`gaitlab::session::write_subject`]).

use gaitlab::trial::subject::{Key, SubjectSource};
use gaitlab::trial::{Side, Subject};

/// A subject value of the pane (a sided one takes "v" for both legs or "right left").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubjectField {
    Mass,
    Height,
    MarkerDiameter,
    LegLength,
    KneeWidth,
    AnkleWidth,
    ElbowWidth,
}

impl SubjectField {
    pub const ALL: [SubjectField; 7] = [
        SubjectField::Mass,
        SubjectField::Height,
        SubjectField::MarkerDiameter,
        SubjectField::LegLength,
        SubjectField::KneeWidth,
        SubjectField::AnkleWidth,
        SubjectField::ElbowWidth,
    ];

    /// Label in the pane.
    pub fn label(self) -> &'static str {
        match self {
            SubjectField::Mass => "mass",
            SubjectField::Height => "height",
            SubjectField::MarkerDiameter => "marker-diameter",
            SubjectField::LegLength => "leg-length",
            SubjectField::KneeWidth => "knee-width",
            SubjectField::AnkleWidth => "ankle-width",
            SubjectField::ElbowWidth => "elbow-width",
        }
    }

    /// The subject keys it sets: one, or right and left.
    pub fn keys(self) -> Vec<Key> {
        let both = |f: fn(Side) -> Key| vec![f(Side::Right), f(Side::Left)];
        match self {
            SubjectField::Mass => vec![Key::MassKg],
            SubjectField::Height => vec![Key::HeightM],
            SubjectField::MarkerDiameter => vec![Key::MarkerDiameter],
            SubjectField::LegLength => both(Key::LegLength),
            SubjectField::KneeWidth => both(Key::KneeWidth),
            SubjectField::AnkleWidth => both(Key::AnkleWidth),
            SubjectField::ElbowWidth => both(Key::ElbowWidth),
        }
    }

    /// The unit shown and typed, and its size in SI.
    fn unit(self) -> (&'static str, f64) {
        match self {
            SubjectField::Mass => ("kg", 1.0),
            SubjectField::Height => ("m", 1.0),
            _ => ("mm", 1e-3),
        }
    }

    /// The typed text as values (SI), each checked against its key's range. Empty text (or
    /// "-") clears the TUI's value: the file's, the manifest's or the estimate stands again.
    pub fn parse(self, text: &str) -> Result<Vec<(Key, f64)>, String> {
        let (unit, scale) = self.unit();
        let t = text.trim();
        if t.is_empty() || t == "-" {
            return Ok(Vec::new());
        }
        // "14", "14 mm", "14mm", "0.014 m", "90 92 mm", "72.5 kg", "1.75 m", "175 cm".
        let size_of = |suffix: &str| match suffix {
            "" => Some(scale),
            "kg" if unit == "kg" => Some(1.0),
            "m" if unit != "kg" => Some(1.0),
            "cm" if unit != "kg" => Some(1e-2),
            "mm" if unit != "kg" => Some(1e-3),
            _ => None,
        };
        let words: Vec<&str> = t.split_whitespace().collect();
        // A unit standing alone at the end is that of every number before it.
        let (words, common) = match words.split_last() {
            Some((last, rest)) if split_unit(last).0.is_empty() => (rest.to_vec(), *last),
            _ => (words, ""),
        };
        let numbers: Vec<f64> = words
            .iter()
            .filter_map(|w| {
                let (num, suffix) = split_unit(w);
                let size = size_of(if suffix.is_empty() { common } else { suffix })?;
                num.parse::<f64>().ok().map(|v| v * size)
            })
            .collect();
        let words = words.len();
        let keys = self.keys();
        let expected = if keys.len() == 2 {
            format!("a value in {unit} for both legs, or right then left (\"90 92\")")
        } else {
            format!("a value in {unit}")
        };
        if numbers.is_empty() || numbers.len() != words || numbers.len() > keys.len() {
            return Err(format!("{}: \"{t}\": expected {expected}", self.label()));
        }
        let values: Vec<(Key, f64)> = keys
            .iter()
            .enumerate()
            .map(|(i, k)| (*k, numbers[i.min(numbers.len() - 1)]))
            .collect();
        for (k, v) in &values {
            k.valid(*v).map_err(|e| format!("{}: {e}", self.label()))?;
        }
        Ok(values)
    }

    /// The value in force and where it comes from: the TUI's, else the subject's (as last
    /// analysed, or as loaded) with its source, else "unknown".
    pub fn shown(self, given: &[(Key, f64)], subject: Option<&Subject>) -> String {
        let keys = self.keys();
        let of_given: Vec<Option<f64>> = keys
            .iter()
            .map(|k| given.iter().find(|(g, _)| g == k).map(|(_, v)| *v))
            .collect();
        if of_given.iter().all(Option::is_some) {
            return format!("{} (tui)", self.values_text(&of_given));
        }
        let Some(s) = subject else {
            return "–".into();
        };
        let values: Vec<Option<f64>> = keys.iter().map(|k| k.get(s)).collect();
        if values.iter().all(Option::is_none) {
            return "unknown".into();
        }
        let source = keys
            .iter()
            .find_map(|k| s.sources.get(&k.name()))
            .map(|src| match src {
                SubjectSource::Estimated(_) => "est.".to_string(),
                other => other.to_string(),
            })
            .unwrap_or_else(|| "file".into());
        format!("{} ({source})", self.values_text(&values))
    }

    /// The text an edit starts from: the TUI's value, in the pane's unit, without the source.
    pub fn edit_text(self, given: &[(Key, f64)]) -> String {
        let values: Vec<Option<f64>> = self
            .keys()
            .iter()
            .map(|k| given.iter().find(|(g, _)| g == k).map(|(_, v)| *v))
            .collect();
        if values.iter().all(Option::is_none) {
            return String::new();
        }
        self.values_text(&values)
            .trim_end_matches(self.unit().0)
            .trim()
            .to_string()
    }

    fn values_text(self, values: &[Option<f64>]) -> String {
        let (unit, scale) = self.unit();
        let one = |v: Option<f64>| match v {
            Some(v) if unit == "mm" => format!("{:.1}", v / scale),
            Some(v) if unit == "m" => format!("{v:.3}"),
            Some(v) => format!("{v:.1}"),
            None => "?".into(),
        };
        match values {
            [a, b] if a.map(|x| (x * 1e6).round()) != b.map(|x| (x * 1e6).round()) => {
                format!("{} {} {unit}", one(*a), one(*b))
            }
            [a, ..] => format!("{} {unit}", one(*a)),
            [] => String::new(),
        }
    }
}

/// "14mm" → ("14", "mm"); "14" → ("14", "").
fn split_unit(w: &str) -> (&str, &str) {
    let i = w.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(w.len());
    (&w[..i], &w[i..])
}

/// Replace the TUI's values of `field` by `values` (none: cleared).
pub fn set_given(given: &mut Vec<(Key, f64)>, field: SubjectField, values: Vec<(Key, f64)>) {
    let keys = field.keys();
    given.retain(|(k, _)| !keys.contains(k));
    given.extend(values);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typed_subject_values_are_read_in_the_panes_units_and_checked() {
        let f = SubjectField::KneeWidth;
        assert_eq!(
            f.parse("105").unwrap(),
            vec![
                (Key::KneeWidth(Side::Right), 0.105),
                (Key::KneeWidth(Side::Left), 0.105)
            ]
        );
        let two = f.parse("100 110").unwrap();
        assert!((two[0].1 - 0.100).abs() < 1e-12 && (two[1].1 - 0.110).abs() < 1e-12);
        assert!((f.parse("0.1 m").unwrap()[0].1 - 0.1).abs() < 1e-12);
        assert!(f.parse("1 2 3").is_err());
        assert!(f.parse("wide").is_err());
        // 5 mm is no knee: refused with the key's range.
        let e = f.parse("5").unwrap_err();
        assert!(e.contains("knee_width_m.right") && e.contains("0.02"), "{e}");
        assert!(SubjectField::Mass.parse("72.5 kg").unwrap()[0].1 == 72.5);
        assert!(SubjectField::Mass.parse("72 mm").is_err());
        assert!(SubjectField::Height.parse("175 cm").unwrap()[0].1 - 1.75 < 1e-12);
        assert!(SubjectField::Mass.parse("").unwrap().is_empty());
        let mut given = Vec::new();
        set_given(&mut given, f, two);
        assert_eq!(f.shown(&given, None), "100.0 110.0 mm (tui)");
        assert_eq!(f.edit_text(&given), "100.0 110.0");
        set_given(&mut given, f, Vec::new());
        assert!(given.is_empty());
    }
}
