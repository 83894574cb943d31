//! Data tables shipped in `data/` (model tables, marker protocols, the demo trial) and
//! colour themes in `themes/`: embedded at build time so the binary works from any folder;
//! `GAITLAB_DATA=<dir>` reads them from `<dir>` instead (same layout as `data/`).

use crate::error::{Error, Result};
use std::path::PathBuf;

/// (path relative to data/, content) of every embedded data file.
const EMBEDDED: &[(&str, &str)] = &[
    (
        "model/segments.csv",
        include_str!("../data/model/segments.csv"),
    ),
    ("model/joints.csv", include_str!("../data/model/joints.csv")),
    (
        "model/markers.csv",
        include_str!("../data/model/markers.csv"),
    ),
    (
        "protocols/lbl44.toml",
        include_str!("../data/protocols/lbl44.toml"),
    ),
];

/// Text of a data file (e.g. "model/segments.csv"), with the path used in messages.
pub fn read(rel: &str) -> Result<(PathBuf, String)> {
    if let Ok(dir) = std::env::var("GAITLAB_DATA") {
        let p = PathBuf::from(dir).join(rel);
        let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        return Ok((p, text));
    }
    EMBEDDED
        .iter()
        .find(|(n, _)| *n == rel)
        .map(|(n, t)| (PathBuf::from("data").join(n), t.to_string()))
        .ok_or_else(|| Error::Trial(format!("data file {rel} is not part of gaitlab")))
}

/// Names of the protocols shipped in data/protocols.
pub fn protocol_names() -> Vec<String> {
    EMBEDDED
        .iter()
        .filter_map(|(n, _)| {
            n.strip_prefix("protocols/")
                .and_then(|s| s.strip_suffix(".toml"))
        })
        .map(str::to_string)
        .collect()
}
