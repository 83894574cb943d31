//! The layered merge: the defaults, then each [`Layer`] in order (manifest `[settings]`, a
//! settings file, command-line flags, TUI edits), each value set by its TOML path and
//! remembered with its [`Source`]; the merged tree is deserialised once into [`Settings`]
//! and validated, and every error names the setting and who set it.

use super::{Preset, Settings};
use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::fmt;
use toml::{Table, Value};

/// Who set a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Origin {
    /// The documented default.
    Default,
    /// The trial's manifest (`[settings]`, `[cycle]`, `[emg]`).
    Manifest,
    /// A settings file (`--settings FILE`; a batch's settings.toml).
    File,
    /// A command-line flag.
    Flag,
    /// An edit in the TUI.
    Tui,
}

impl Origin {
    /// The word used in `gaitlab settings` and report.json.
    pub fn key(self) -> &'static str {
        match self {
            Origin::Default => "default",
            Origin::Manifest => "manifest",
            Origin::File => "file",
            Origin::Flag => "flag",
            Origin::Tui => "tui",
        }
    }
}

/// Where one value came from: the origin and the particular (file, flag, preset, key).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    pub origin: Origin,
    /// E.g. "subject01.toml [settings] muscles", "--legs", "preset thesis"; may be empty.
    pub detail: String,
}

impl Source {
    /// The documented default.
    pub fn default_value() -> Source {
        Source {
            origin: Origin::Default,
            detail: String::new(),
        }
    }
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.detail.is_empty() {
            f.write_str(self.origin.key())
        } else {
            write!(f, "{} {}", self.origin.key(), self.detail)
        }
    }
}

/// One value of a layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// TOML path, e.g. "signal.marker_cutoff_hz".
    pub path: String,
    pub value: Value,
    /// How the layer spelt it (a flag, a manifest key).
    pub detail: String,
}

/// The values one origin sets, in the order they were given; a later value of a path
/// replaces an earlier one (and everything under it).
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    pub origin: Origin,
    /// The file it was read from (manifest, settings file), for messages.
    pub name: String,
    /// A preset applied before the entries.
    pub preset: Option<(Preset, String)>,
    pub entries: Vec<Entry>,
    /// Deprecated spellings met while reading (shown by `check`).
    pub notes: Vec<String>,
}

/// Old names that keep working: (old path, new path, note).
const DEPRECATED: &[(&str, &str)] = &[
    // `[settings] muscles = "both"` named the legs before the muscles section existed.
    ("muscles", "muscles.legs"),
    ("ankle", "optimization.ankle_dofs"),
    ("optimization.ankle", "optimization.ankle_dofs"),
];

/// Paths that are valid though absent from the defaults (optional values).
const OPTIONAL: &[&str] = &[
    "cycle.start_s",
    "cycle.end_s",
    "cycle.side",
    "cycle.label",
    "export.figure_width_mm",
];

impl Layer {
    /// An empty layer.
    pub fn new(origin: Origin, name: impl Into<String>) -> Layer {
        Layer {
            origin,
            name: name.into(),
            preset: None,
            entries: Vec::new(),
            notes: Vec::new(),
        }
    }
    /// Whether it sets nothing.
    pub fn is_empty(&self) -> bool {
        self.preset.is_none() && self.entries.is_empty()
    }
    /// Set `path` to `value` (replacing what this layer set there or below it).
    pub fn set(&mut self, path: &str, value: Value, detail: impl Into<String>) {
        let under = format!("{path}.");
        self.entries.retain(|e| e.path != path && !e.path.starts_with(&under));
        self.entries.push(Entry {
            path: path.to_string(),
            value,
            detail: detail.into(),
        });
    }
    /// Remove what this layer sets at `path` or below it.
    pub fn unset(&mut self, path: &str) {
        let under = format!("{path}.");
        self.entries.retain(|e| e.path != path && !e.path.starts_with(&under));
    }
    /// Set `path` from text as a user types it: on/off for switches, numbers, words; the
    /// type is the default's at that path. Unknown paths are refused.
    pub fn set_text(&mut self, path: &str, text: &str, detail: impl Into<String>) -> Result<()> {
        let value = parse_text(path, text)?;
        self.set(path, value, detail);
        Ok(())
    }
    /// The analysed cycle from text: `START-END` in seconds, a stride's label (`L2`), a side
    /// (`left`), or `auto` (the best stride).
    pub fn set_cycle(&mut self, text: &str, detail: &str) -> Result<()> {
        let expected = || {
            Error::setting(
                "cycle",
                format!(
                    "'{text}': expected auto, START-END in seconds (1.1-2.2), a stride as check lists it (R1, L2) or a side (left, right)"
                ),
            )
        };
        self.set("cycle", Value::Table(Table::new()), detail);
        let word = text.trim();
        if word.eq_ignore_ascii_case("auto") || word.is_empty() {
            return Ok(());
        }
        if word.eq_ignore_ascii_case("left") || word.eq_ignore_ascii_case("right") {
            self.set("cycle.side", Value::String(word.to_ascii_lowercase()), detail);
            return Ok(());
        }
        if let Ok(label) = super::CycleLabel::try_from(word.to_string()) {
            self.set("cycle.label", Value::String(label.to_string()), detail);
            return Ok(());
        }
        let t = word.trim_end_matches('s').trim();
        let v: Vec<f64> = t
            .split(['-', ' ', ','])
            .filter(|p| !p.is_empty())
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| expected())?;
        let [a, b] = v[..] else { return Err(expected()) };
        self.set("cycle.start_s", Value::Float(a), detail);
        self.set("cycle.end_s", Value::Float(b), detail);
        Ok(())
    }
    /// Apply `preset` before this layer's entries.
    pub fn set_preset(&mut self, preset: Preset, detail: impl Into<String>) {
        // A preset replaces this layer's own values of the paths it sets.
        for p in Preset::PATHS {
            self.unset(p);
        }
        self.preset = Some((preset, detail.into()));
    }
    /// A layer from a TOML table as written in a manifest's `[settings]` or a settings file:
    /// sections (`[settings.signal]`), `preset = "thesis"`, and as a shorthand the leaf names
    /// that are unique across sections (`marker_cutoff_hz = 4`, `knee = "hinge"`); old names
    /// are accepted with a note.
    pub fn from_table(origin: Origin, name: impl Into<String>, prefix: &str, table: &Table) -> Result<Layer> {
        let mut layer = Layer::new(origin, name);
        layer.read_table(prefix, "", table)?;
        Ok(layer)
    }

    fn read_table(&mut self, prefix: &str, section: &str, table: &Table) -> Result<()> {
        let sections = schema();
        for (key, value) in table {
            let spelt = if section.is_empty() {
                format!("{prefix}{key}")
            } else {
                format!("{prefix}{section}.{key}")
            };
            let full = if section.is_empty() {
                key.clone()
            } else {
                format!("{section}.{key}")
            };
            if section.is_empty() && key == "preset" {
                let word = value.as_str().ok_or_else(|| {
                    Error::setting(
                        spelt.clone(),
                        format!("expected gait2392, thesis or mocoinverse ({})", self.name),
                    )
                })?;
                self.set_preset(Preset::parse(word)?, format!("{spelt} = \"{word}\""));
                continue;
            }
            if let Value::Table(sub) = value
                && sections.sections.contains(&full)
            {
                self.read_table(prefix, &full, sub)?;
                continue;
            }
            let path = match resolve_key(&sections, section, key) {
                Ok((path, note)) => {
                    if let Some(n) = note {
                        self.notes.push(format!("{} {spelt}: {n}", self.name));
                    }
                    path
                }
                Err(why) => {
                    return Err(Error::setting(spelt, format!("{why} ({})", self.name)));
                }
            };
            self.set(&path, value.clone(), spelt);
        }
        Ok(())
    }
    /// This layer as a settings file (TOML with sections), e.g. a batch's settings.toml.
    pub fn to_toml(&self) -> String {
        let mut root = Table::new();
        for e in &self.entries {
            insert(&mut root, &e.path, e.value.clone());
        }
        let mut text = String::new();
        if let Some((p, _)) = &self.preset {
            text.push_str(&format!("preset = \"{}\"\n", p.key()));
        }
        text.push_str(&toml::to_string(&root).unwrap_or_default());
        text
    }
}

/// The known settings: every leaf path and the section tables.
struct Schema {
    leaves: Vec<String>,
    sections: Vec<String>,
    defaults: Table,
}

fn schema() -> Schema {
    let defaults = default_table();
    let mut leaves = Vec::new();
    let mut sections = Vec::new();
    fn walk(t: &Table, prefix: &str, leaves: &mut Vec<String>, sections: &mut Vec<String>) {
        for (k, v) in t {
            let p = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                Value::Table(sub) => {
                    sections.push(p.clone());
                    walk(sub, &p, leaves, sections);
                }
                _ => leaves.push(p),
            }
        }
    }
    walk(&defaults, "", &mut leaves, &mut sections);
    leaves.extend(OPTIONAL.iter().map(|s| s.to_string()));
    Schema {
        leaves,
        sections,
        defaults,
    }
}

/// The defaults as a TOML tree.
fn default_table() -> Table {
    match Value::try_from(Settings::default()) {
        Ok(Value::Table(t)) => t,
        // The defaults are plain numbers, words and switches: always a table.
        _ => Table::new(),
    }
}

/// The full path of `key` written in `section` ("" at the top): itself when known, an old
/// name's new path (with a note), or at the top a leaf name unique across sections.
fn resolve_key(s: &Schema, section: &str, key: &str) -> std::result::Result<(String, Option<String>), String> {
    let full = if section.is_empty() {
        key.to_string()
    } else {
        format!("{section}.{key}")
    };
    if s.leaves.contains(&full) {
        return Ok((full, None));
    }
    if let Some((_, new)) = DEPRECATED.iter().find(|(old, _)| *old == full) {
        return Ok((
            new.to_string(),
            Some(format!("is an old name of {new}: it still works, but write {new}")),
        ));
    }
    if section.is_empty() {
        let matches: Vec<&String> = s.leaves.iter().filter(|p| p.rsplit('.').next() == Some(key)).collect();
        match matches.as_slice() {
            [one] => return Ok(((*one).clone(), None)),
            [] => {}
            many => {
                return Err(format!(
                    "ambiguous: write it in its section ({})",
                    many.iter().map(|p| p.as_str()).collect::<Vec<_>>().join(" or ")
                ));
            }
        }
    }
    Err(format!("unknown setting{}", suggestion(s, key)))
}

/// ": did you mean …?" for the known path closest to `key`.
fn suggestion(s: &Schema, key: &str) -> String {
    // A dotted key against the full paths, a bare word against the last words.
    let word = |p: &str| -> String {
        if key.contains('.') {
            p.to_string()
        } else {
            p.rsplit('.').next().unwrap_or(p).to_string()
        }
    };
    s.leaves
        .iter()
        .map(|p| (edit_distance(&word(p), key), p))
        .filter(|(d, _)| *d <= 3)
        .min()
        .map(|(_, p)| format!(": did you mean {p}?"))
        .unwrap_or_default()
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for j in 0..b.len() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != b[j])).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// A value typed by a user for `path`, read as the default's type there.
pub(crate) fn parse_text(path: &str, text: &str) -> Result<Value> {
    let s = schema();
    if !s.leaves.iter().any(|l| l == path) {
        return Err(Error::setting(path, format!("unknown setting{}", suggestion(&s, path))));
    }
    let t = text.trim();
    let default = lookup(&s.defaults, path);
    let bad = |what: &str| Error::setting(path, format!("'{t}': expected {what}"));
    Ok(match default {
        Some(Value::Boolean(_)) => match t.to_ascii_lowercase().as_str() {
            "on" | "true" | "yes" => Value::Boolean(true),
            "off" | "false" | "no" => Value::Boolean(false),
            _ => return Err(bad("on or off")),
        },
        Some(Value::Integer(_)) => Value::Integer(t.parse().map_err(|_| bad("a whole number"))?),
        Some(Value::Array(_)) => {
            let v: std::result::Result<Vec<f64>, _> = t
                .split([',', ' '])
                .filter(|p| !p.is_empty())
                .map(str::parse::<f64>)
                .collect();
            Value::Array(
                v.map_err(|_| bad("numbers separated by commas"))?
                    .into_iter()
                    .map(Value::Float)
                    .collect(),
            )
        }
        Some(Value::String(_)) => Value::String(t.to_string()),
        // Numbers, and optional numbers such as a cut-off, which also take a word ("none").
        _ => match t.parse::<f64>() {
            Ok(x) => Value::Float(x),
            Err(_) => {
                let word = Value::String(t.to_string());
                let mut one = s.defaults.clone();
                insert(&mut one, path, word.clone());
                if Value::Table(one).try_into::<Settings>().is_err() {
                    return Err(bad("a number"));
                }
                word
            }
        },
    })
}

/// The default value at `path` as a user writes it ("6", "sinmf", "on"); None for a path
/// without a default (an optional value).
pub fn default_text(path: &str) -> Option<String> {
    lookup(&default_table(), path).map(value_text)
}

/// A value as a user writes it: words without quotes, switches as on/off.
pub(crate) fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Boolean(b) => if *b { "on" } else { "off" }.to_string(),
        Value::Array(a) => a.iter().map(value_text).collect::<Vec<_>>().join(","),
        Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}

/// The value at `path` of `settings` as a user writes it.
pub fn current_text(settings: &Settings, path: &str) -> Option<String> {
    match Value::try_from(settings) {
        Ok(Value::Table(t)) => lookup(&t, path).map(value_text),
        _ => None,
    }
}

fn lookup<'a>(t: &'a Table, path: &str) -> Option<&'a Value> {
    let mut parts = path.split('.').peekable();
    let mut cur = t;
    while let Some(p) = parts.next() {
        let v = cur.get(p)?;
        if parts.peek().is_none() {
            return Some(v);
        }
        cur = v.as_table()?;
    }
    None
}

fn insert(t: &mut Table, path: &str, value: Value) {
    match path.split_once('.') {
        None => {
            t.insert(path.to_string(), value);
        }
        Some((head, rest)) => {
            let sub = t.entry(head.to_string()).or_insert_with(|| Value::Table(Table::new()));
            if !sub.is_table() {
                *sub = Value::Table(Table::new());
            }
            if let Value::Table(sub) = sub {
                insert(sub, rest, value);
            }
        }
    }
}

/// The layers above the defaults, in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Layers(pub Vec<Layer>);

/// The settings in force and where each value came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Effective {
    pub settings: Settings,
    /// Source of every value not at its default, by path.
    pub sources: BTreeMap<String, Source>,
    /// Notes on old names, from every layer.
    pub notes: Vec<String>,
}

impl Layers {
    /// The defaults with `layers` applied, in order.
    pub fn new(layers: Vec<Layer>) -> Layers {
        Layers(layers.into_iter().filter(|l| !l.is_empty()).collect())
    }
    /// Merge, deserialise once, validate.
    pub fn resolve(&self) -> Result<Effective> {
        let s = schema();
        let mut tree = s.defaults.clone();
        let mut sources: BTreeMap<String, Source> = BTreeMap::new();
        let mut notes = Vec::new();
        for layer in &self.0 {
            notes.extend(layer.notes.iter().cloned());
            for (e, source) in layer_values(layer) {
                let known = s.leaves.contains(&e.path) || (s.sections.contains(&e.path) && e.value.is_table());
                if !known {
                    return Err(Error::setting(
                        &e.path,
                        format!("unknown setting{} (from {source})", suggestion(&s, &e.path)),
                    ));
                }
                let under = format!("{}.", e.path);
                sources.retain(|k, _| k != &e.path && !k.starts_with(&under));
                replace(&mut tree, &e.path, e.value.clone());
                sources.insert(e.path.clone(), source);
            }
        }
        let settings: Settings = Value::Table(tree.clone()).try_into().map_err(|_| {
            // Name the value at fault: the first that does not read on its own.
            sources
                .iter()
                .find_map(|(path, source)| {
                    let mut one = s.defaults.clone();
                    replace(&mut one, path, lookup(&tree, path)?.clone());
                    let r: std::result::Result<Settings, _> = Value::Table(one).try_into();
                    r.err()
                        .map(|e| Error::setting(path, format!("{} (from {source})", e.message())))
                })
                .unwrap_or_else(|| Error::setting("settings", "the values do not fit together"))
        })?;
        settings.validate().map_err(|e| match e {
            Error::Setting { name, message } => {
                let from = sources.get(&name).map(|s| format!(" (from {s})")).unwrap_or_default();
                Error::Setting {
                    name,
                    message: format!("{message}{from}"),
                }
            }
            other => other,
        })?;
        Ok(Effective {
            settings,
            sources,
            notes,
        })
    }
}

/// A layer's values with their sources: the preset's first, then its entries.
fn layer_values(layer: &Layer) -> Vec<(Entry, Source)> {
    let source = |detail: &str| Source {
        origin: layer.origin,
        detail: if layer.name.is_empty() || layer.origin == Origin::Flag || layer.origin == Origin::Tui {
            detail.to_string()
        } else if detail.is_empty() {
            layer.name.clone()
        } else {
            format!("{} {detail}", layer.name)
        },
    };
    let mut out = Vec::new();
    if let Some((preset, detail)) = &layer.preset {
        let mut s = Settings::default();
        preset.apply(&mut s);
        if let Ok(Value::Table(t)) = Value::try_from(&s) {
            for p in Preset::PATHS {
                if let Some(v) = lookup(&t, p) {
                    let e = Entry {
                        path: p.to_string(),
                        value: v.clone(),
                        detail: detail.clone(),
                    };
                    out.push((e, source(detail)));
                }
            }
        }
    }
    for e in &layer.entries {
        out.push((e.clone(), source(&e.detail)));
    }
    out
}

fn replace(t: &mut Table, path: &str, value: Value) {
    insert(t, path, value)
}

impl Effective {
    /// The documented defaults.
    pub fn defaults() -> Effective {
        Effective {
            settings: Settings::default(),
            sources: BTreeMap::new(),
            notes: Vec::new(),
        }
    }
    /// Where the value at `path` came from.
    pub fn source(&self, path: &str) -> Source {
        let mut p = path;
        loop {
            if let Some(s) = self.sources.get(p) {
                return s.clone();
            }
            match p.rsplit_once('.') {
                Some((head, _)) => p = head,
                None => return Source::default_value(),
            }
        }
    }
    fn tree(&self) -> Table {
        match Value::try_from(&self.settings) {
            Ok(Value::Table(t)) => t,
            _ => Table::new(),
        }
    }
    /// The settings as TOML, each value with a comment naming its source.
    pub fn to_commented_toml(&self) -> String {
        let mut out = String::new();
        if let Some(p) = Preset::of(&self.settings) {
            out.push_str(&format!("# muscle model: preset {}\n", p.key()));
        } else {
            out.push_str("# muscle model: custom (neither preset)\n");
        }
        for note in &self.notes {
            out.push_str(&format!("# note: {note}\n"));
        }
        self.write_section(&self.tree(), "", &mut out);
        out
    }
    fn write_section(&self, t: &Table, prefix: &str, out: &mut String) {
        let leaves: Vec<(&String, &Value)> = t.iter().filter(|(_, v)| !v.is_table()).collect();
        if !prefix.is_empty() {
            out.push_str(&format!("\n[{prefix}]\n"));
            if leaves.is_empty() && t.is_empty() {
                let hint = if prefix == "cycle" {
                    " (none: the best stride)"
                } else {
                    ""
                };
                out.push_str(&format!("# {}{hint}\n", self.source(prefix)));
            }
        }
        let width = leaves
            .iter()
            .map(|(k, v)| k.len() + v.to_string().len())
            .max()
            .unwrap_or(0);
        for (k, v) in &leaves {
            let path = if prefix.is_empty() {
                (*k).clone()
            } else {
                format!("{prefix}.{k}")
            };
            let text = format!("{k} = {v}");
            out.push_str(&format!("{text:<w$}  # {}\n", self.source(&path), w = width + 3));
        }
        for (k, v) in t {
            if let Value::Table(sub) = v {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                self.write_section(sub, &p, out);
            }
        }
    }
    /// The settings as JSON: each value `{"value": …, "source": …}`, by section.
    pub fn to_json(&self) -> serde_json::Value {
        fn walk(e: &Effective, t: &Table, prefix: &str) -> serde_json::Value {
            let mut m = serde_json::Map::new();
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                let j = match v {
                    Value::Table(sub) => walk(e, sub, &p),
                    other => serde_json::json!({
                        "value": serde_json::to_value(other).unwrap_or(serde_json::Value::Null),
                        "source": e.source(&p).to_string(),
                    }),
                };
                m.insert(k.clone(), j);
            }
            serde_json::Value::Object(m)
        }
        let mut j = walk(self, &self.tree(), "");
        if let serde_json::Value::Object(m) = &mut j {
            m.insert(
                "preset".into(),
                serde_json::json!(Preset::of(&self.settings).map_or("custom", |p| p.key())),
            );
            m.insert("notes".into(), serde_json::json!(self.notes));
        }
        j
    }
    /// `{path: source}` of every value not at its default (report.json `settings_sources`).
    pub fn sources_json(&self) -> serde_json::Value {
        serde_json::Value::Object(
            self.sources
                .iter()
                .map(|(k, s)| (k.clone(), serde_json::json!(s.to_string())))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Table {
        text.parse().unwrap()
    }

    #[test]
    fn layers_merge_in_order_and_remember_their_sources() {
        let manifest = Layer::from_table(
            Origin::Manifest,
            "walk.toml",
            "[settings] ",
            &table("marker_cutoff_hz = 4\nmuscles = \"both\"\n[optimization]\ncost = \"ciams\""),
        )
        .unwrap();
        assert_eq!(manifest.notes.len(), 1, "{:?}", manifest.notes);
        assert!(manifest.notes[0].contains("muscles.legs"), "{:?}", manifest.notes);
        let mut flags = Layer::new(Origin::Flag, "");
        flags
            .set_text("signal.marker_cutoff_hz", "none", "--marker-cutoff-hz")
            .unwrap();
        let e = Layers::new(vec![manifest, flags]).resolve().unwrap();
        assert_eq!(e.settings.signal.marker_cutoff_hz, None);
        assert_eq!(e.settings.muscles.legs, super::super::Legs::Both);
        assert_eq!(e.settings.optimization.cost, super::super::CostChoice::Ciams);
        assert_eq!(
            e.source("signal.marker_cutoff_hz").to_string(),
            "flag --marker-cutoff-hz"
        );
        assert_eq!(
            e.source("muscles.legs").to_string(),
            "manifest walk.toml [settings] muscles"
        );
        assert_eq!(e.source("signal.force_cutoff_hz").to_string(), "default");
        let text = e.to_commented_toml();
        assert!(text.contains("marker_cutoff_hz = \"none\""), "{text}");
        assert!(text.contains("# flag --marker-cutoff-hz"), "{text}");
    }

    #[test]
    fn bad_values_are_refused_naming_the_setting_and_its_source() {
        let mut flags = Layer::new(Origin::Flag, "");
        flags
            .set_text("signal.marker_cutoff_hz", "-3", "--marker-cutoff-hz")
            .unwrap();
        let e = Layers::new(vec![flags]).resolve().unwrap_err().to_string();
        assert!(
            e.contains("signal.marker_cutoff_hz") && e.contains("--marker-cutoff-hz"),
            "{e}"
        );
        let mut flags = Layer::new(Origin::Flag, "");
        flags.set_text("optimization.cost", "cheapest", "--cost").unwrap();
        let e = Layers::new(vec![flags]).resolve().unwrap_err().to_string();
        assert!(
            e.contains("optimization.cost") && e.contains("cheapest") && e.contains("--cost"),
            "{e}"
        );
        let e = Layer::from_table(Origin::Manifest, "t.toml", "[settings] ", &table("marker_cutof_hz = 4"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("did you mean signal.marker_cutoff_hz"), "{e}");
        let e = Layer::from_table(Origin::Manifest, "t.toml", "[settings] ", &table("tolerance = 1e-9"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("ambiguous"), "{e}");
        assert!(parse_text("muscles.passive", "maybe").is_err());
    }

    #[test]
    fn a_preset_sets_its_values_and_is_recognised() {
        let mut l = Layer::new(Origin::Flag, "");
        l.set_preset(Preset::Thesis, "--preset thesis");
        l.set_text("muscles.curves", "thelen2003", "--curves").unwrap();
        let e = Layers::new(vec![l]).resolve().unwrap();
        assert_eq!(e.settings.kinematics.knee, super::super::KneeModel::Hinge);
        assert_eq!(e.source("kinematics.knee").to_string(), "flag --preset thesis");
        assert_eq!(Preset::of(&e.settings), None, "thelen curves make it custom");
        let mut s = Settings::default();
        assert_eq!(Preset::of(&s), Some(Preset::Gait2392));
        Preset::Thesis.apply(&mut s);
        assert_eq!(Preset::of(&s), Some(Preset::Thesis));
        // MocoInverse's model from the thesis': every value of the thesis reset.
        Preset::Mocoinverse.apply(&mut s);
        assert_eq!(Preset::of(&s), Some(Preset::Mocoinverse));
        assert_eq!(s.muscles.paths, super::super::PathModel::Gait2392);
        assert_eq!(s.kinematics.knee, Settings::default().kinematics.knee);
        assert!(!s.muscles.passive && s.muscles.active_width_scale == 1.5);
        // Passive forces back on: no longer MocoInverse's, nor gait2392's.
        s.muscles.passive = true;
        assert_eq!(Preset::of(&s), None);
    }

    #[test]
    fn a_layer_written_as_a_file_reads_back_the_same() {
        let mut l = Layer::new(Origin::Flag, "");
        l.set_preset(Preset::Thesis, "--preset thesis");
        l.set_text("signal.force_cutoff_hz", "none", "").unwrap();
        l.set_text("muscles.f0_scale", "1.5", "").unwrap();
        let text = l.to_toml();
        let back = Layer::from_table(Origin::File, "settings.toml", "", &table(&text)).unwrap();
        let a = Layers::new(vec![l]).resolve().unwrap().settings;
        let b = Layers::new(vec![back]).resolve().unwrap().settings;
        assert_eq!(a, b, "{text}");
    }
}
