//! Data tables shipped in `data/` (model tables, marker protocols, the demo trial):
//! embedded at build time so the binary works from any folder, or read from a folder of the
//! same layout ([`Files`]). [`Data`] is one such source with the tables parsed from it, each
//! once: the process's (`GAITLAB_DATA=<dir>`, read once at first use) or one a caller makes
//! and passes in the pipeline's context.

use crate::error::{Error, Result};
use std::any::Any;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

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
    "protocols/codamotion-gait.toml",
    "protocols/ist-motion-monitor.toml",
    "protocols/cluster-functional.toml",
    "vendor/plug-in-gait.csv",
    "segments/dempster-plug-in-gait.csv",
    "segments/clinical_columns.csv",
    "qa/angle_ranges.csv",
    "emg/channel_names.csv",
    "session/clinical_panel.csv",
    "subject/parameters.csv",
    "subject/estimates.csv",
    "session/normative_names.csv",
    "session/gps_variables.csv",
    "session/normative_parameters.csv",
    "demo/pattern.csv",
    "demo/trial.toml",
    "demo/demo.trc",
    "demo/demo_grf.mot",
    "demo/truth.csv",
];

/// Where the data files come from: the ones embedded in the binary, or a folder.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Files {
    dir: Option<PathBuf>,
}

impl Files {
    /// The files embedded at build time.
    pub fn embedded() -> Files {
        Files { dir: None }
    }
    /// The files of `dir` (same layout as `data/`).
    pub fn from_dir(dir: impl Into<PathBuf>) -> Files {
        Files { dir: Some(dir.into()) }
    }
    /// Text of a data file (e.g. "model/segments.csv"), with the path used in messages.
    pub fn read(&self, rel: &str) -> Result<(PathBuf, String)> {
        if let Some(dir) = &self.dir {
            let p = dir.join(rel);
            let text = crate::io::read_text_limited(&p, crate::io::MAX_TEXT_BYTES)?;
            return Ok((p, text));
        }
        EMBEDDED
            .iter()
            .find(|(n, _)| *n == rel)
            .map(|(n, t)| (PathBuf::from("data").join(n), t.to_string()))
            .ok_or_else(|| Error::Trial(format!("data file {rel} is not part of gaitlab")))
    }
    /// Names of the protocols shipped in data/protocols (a folder's own, when it has them).
    pub fn protocol_names(&self) -> Vec<String> {
        if let Some(dir) = &self.dir
            && let Ok(rd) = std::fs::read_dir(dir.join("protocols"))
        {
            let mut names: Vec<String> = rd
                .filter_map(|e| e.ok())
                .filter_map(|e| {
                    let n = e.file_name().to_string_lossy().to_string();
                    n.strip_suffix(".toml").map(str::to_string)
                })
                .collect();
            names.sort();
            return names;
        }
        EMBEDDED
            .iter()
            .filter_map(|(n, _)| n.strip_prefix("protocols/").and_then(|s| s.strip_suffix(".toml")))
            .map(str::to_string)
            .collect()
    }
    /// Folder holding the demo trial, written on first use to the temporary folder (one per
    /// gaitlab version; files are rewritten only when missing or different).
    pub fn demo_dir(&self) -> Result<PathBuf> {
        let dir = std::env::temp_dir().join(format!("gaitlab-demo-{}", env!("CARGO_PKG_VERSION")));
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        for name in ["trial.toml", "demo.trc", "demo_grf.mot", "truth.csv"] {
            let (_, text) = self.read(&format!("demo/{name}"))?;
            let p = dir.join(name);
            if std::fs::read_to_string(&p).ok().as_deref() != Some(text.as_str()) {
                crate::io::atomic_write(&p, text.as_bytes())?;
            }
        }
        Ok(dir)
    }
}

/// A data source and what has been parsed from it: each table type once ([`Data::cached`]).
pub struct Data {
    pub files: Arc<Files>,
    cache: Mutex<Vec<Arc<dyn Any + Send + Sync>>>,
}

impl std::fmt::Debug for Data {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Data")
            .field("files", &self.files)
            .finish_non_exhaustive()
    }
}

impl Data {
    /// A source of `files`, nothing parsed yet.
    pub fn new(files: Files) -> Data {
        Data {
            files: Arc::new(files),
            cache: Mutex::new(Vec::new()),
        }
    }
    /// The process's data: `GAITLAB_DATA=<dir>` when set (read once, at first use), else
    /// the embedded files.
    pub fn process() -> &'static Data {
        static PROCESS: OnceLock<Data> = OnceLock::new();
        PROCESS.get_or_init(|| {
            Data::new(match std::env::var_os("GAITLAB_DATA") {
                Some(dir) => Files::from_dir(dir),
                None => Files::embedded(),
            })
        })
    }
    /// The value of type `T` made from these files by `load`, made once and shared after.
    pub fn cached<T: Any + Send + Sync>(&self, load: impl FnOnce(&Arc<Files>) -> Result<T>) -> Result<Arc<T>> {
        let find = || {
            let cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            cache.iter().find_map(|v| v.clone().downcast::<T>().ok())
        };
        if let Some(v) = find() {
            return Ok(v);
        }
        // Loaded without the lock (a load may itself use the cache); a value another thread
        // stored meanwhile wins.
        let v = Arc::new(load(&self.files)?);
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(w) = cache.iter().find_map(|w| w.clone().downcast::<T>().ok()) {
            return Ok(w);
        }
        cache.push(v.clone());
        Ok(v)
    }
}
