//! Data tables shipped in `data/` (model tables, marker protocols, the demo trial) and
//! colour themes in `themes/`: embedded at build time so the binary works from any folder;
//! `GAITLAB_DATA=<dir>` reads them from `<dir>` instead (same layout as `data/`).

use crate::error::{Error, Result};
use std::path::PathBuf;

macro_rules! embed {
    ($($p:literal),* $(,)?) => { &[$(($p, include_str!(concat!("../data/", $p)))),*] };
}

/// (path relative to data/, content) of every embedded data file.
const EMBEDDED: &[(&str, &str)] = embed![
    "model/segments.csv",
    "model/joints.csv",
    "model/markers.csv",
    "model/muscles.csv",
    "model/muscles_gait2392.csv",
    "model/moving_points_gait2392.csv",
    "model/calibration_gait2392.csv",
    "model/walking_range.csv",
    "model/muscle_reference.csv",
    "model/muscle_volumes.csv",
    "model/muscle_volume_total.csv",
    "model/knee_slide_gait2392.csv",
    "model/muscle_frames.csv",
    "model/muscle_actions.csv",
    "protocols/lbl44.toml",
    "protocols/opensim-gait2354.toml",
    "protocols/rajagopal2016.toml",
    "protocols/pig-lower.toml",
    "protocols/pig-lower-sacr.toml",
    "protocols/pig-fullbody.toml",
    "protocols/cgm2.toml",
    "protocols/helen-hayes.toml",
    "protocols/helen-hayes-fullbody.toml",
    "protocols/walking2-clusters.toml",
    "vendor/plug-in-gait.csv",
    "qa/angle_ranges.csv",
    "emg/channel_names.csv",
    "session/clinical_panel.csv",
    "session/normative_names.csv",
    "demo/pattern.csv",
    "demo/trial.toml",
    "demo/demo.trc",
    "demo/demo_grf.mot",
    "demo/truth.csv",
];

/// Folder holding the embedded demo trial, written on first use to the temporary folder
/// (one per gaitlab version; files are rewritten only when missing or different).
pub fn demo_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("gaitlab-demo-{}", env!("CARGO_PKG_VERSION")));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    for name in ["trial.toml", "demo.trc", "demo_grf.mot", "truth.csv"] {
        let (_, text) = read(&format!("demo/{name}"))?;
        let p = dir.join(name);
        if std::fs::read_to_string(&p).ok().as_deref() != Some(text.as_str()) {
            crate::io::atomic_write(&p, text.as_bytes())?;
        }
    }
    Ok(dir)
}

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
        .filter_map(|(n, _)| n.strip_prefix("protocols/").and_then(|s| s.strip_suffix(".toml")))
        .map(str::to_string)
        .collect()
}
