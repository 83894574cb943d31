//! A low-pass cut-off as written by users (manifest, command line, settings files): a
//! number in Hz, or "none" / "off" for no filtering. Below both `trial` and `signal`.

use serde::{Deserialize, Deserializer, Serializer};

/// Write a number, or "none".
pub(crate) fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(x) => s.serialize_f64(*x),
        None => s.serialize_str("none"),
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Raw {
    Num(f64),
    Text(String),
}

/// Read a number, or "none" / "off".
pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    match Raw::deserialize(d)? {
        Raw::Num(x) => Ok(Some(x)),
        Raw::Text(t) if t.eq_ignore_ascii_case("none") || t.eq_ignore_ascii_case("off") => Ok(None),
        Raw::Text(t) => Err(serde::de::Error::custom(format!(
            "expected a cut-off in Hz or \"none\", found '{t}'"
        ))),
    }
}
