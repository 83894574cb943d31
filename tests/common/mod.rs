//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/trials` beside the project, or None (the caller skips, saying why).
pub fn shared_trials() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/trials");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!(
            "skipped: {} is absent (the shared gait trials are not beside the project)",
            p.display()
        );
        None
    }
}

/// A manifest under tests/fixtures/trials.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/trials")
        .join(name)
}

/// Assert `a` is within `tol` of `b`.
pub fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol})");
}

/// The embedded demo trial, read from data/demo.
pub fn demo_trial() -> gaitlab::trial::Trial {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demo");
    gaitlab::trial::load_trial(
        &gaitlab::trial::TrialSource::resolve(&dir).unwrap(),
        &Default::default(),
    )
    .unwrap()
}

/// Settings for the demo (noise-free: no filtering) with the given costs.
pub fn demo_settings(cost: gaitlab::optim::CostChoice) -> gaitlab::pipeline::Settings {
    let mut s = gaitlab::pipeline::Settings::default();
    s.signal.marker_cutoff_hz = None;
    s.signal.force_cutoff_hz = None;
    s.optimization.cost = cost;
    // The demo's markers were made with the thesis' hinge knees (its manifest says so too).
    s.kinematics.knee = gaitlab::kinematics::KneeModel::Hinge;
    s
}

/// The demo analysed through its kinematics and dynamics (no static optimization).
pub fn demo_without_optimization() -> gaitlab::pipeline::Results {
    gaitlab::pipeline::run(
        &demo_trial(),
        &demo_settings(gaitlab::optim::CostChoice::None),
        None,
        &Default::default(),
    )
    .unwrap()
}

/// A fixture manifest over the shared trials, run with its own settings as `edit` changes
/// them: the trial and its results (None, saying so, without ../shared).
pub fn run_fixture(
    manifest: &str,
    edit: impl Fn(&mut gaitlab::pipeline::Settings),
) -> Option<(gaitlab::trial::Trial, gaitlab::pipeline::Results)> {
    shared_trials()?;
    let t = gaitlab::trial::load_trial(
        &gaitlab::trial::TrialSource::resolve(&fixture(manifest)).unwrap(),
        &Default::default(),
    )
    .unwrap();
    let mut s = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    edit(&mut s);
    let r = gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &t, &s).unwrap();
    Some((t, r))
}

/// `a.zip_eq(b)`: `zip` that first asserts both sides have the same length, so that a
/// comparison of two sequences cannot pass by checking only the shorter one's items.
pub trait ZipEq: ExactSizeIterator + Sized {
    fn zip_eq<J>(self, other: J) -> std::iter::Zip<Self, J::IntoIter>
    where
        J: IntoIterator,
        J::IntoIter: ExactSizeIterator,
    {
        let other = other.into_iter();
        assert_eq!(self.len(), other.len(), "paired sequences of different lengths");
        self.zip(other)
    }
}

impl<I: ExactSizeIterator> ZipEq for I {}

/// Byte offset of a parameter's "offset to next" field (Intel parameter section), by a
/// walker of this test's own (independent of gaitlab's reader).
pub fn param_offset(b: &[u8], group: &str, name: &str) -> Option<usize> {
    let start = (b[0] as usize - 1) * 512;
    let mut pos = start + 4;
    let mut groups = std::collections::HashMap::new();
    let mut found = Vec::new();
    while pos + 2 < b.len() {
        let nl = b[pos] as i8;
        let id = b[pos + 1] as i8;
        let n = nl.unsigned_abs() as usize;
        if n == 0 {
            break;
        }
        let nm = String::from_utf8_lossy(&b[pos + 2..pos + 2 + n]).to_ascii_uppercase();
        let op = pos + 2 + n;
        let off = i16::from_le_bytes([b[op], b[op + 1]]);
        if id < 0 {
            groups.insert(-id, nm);
        } else {
            found.push((id, nm, op));
        }
        if off <= 0 {
            break;
        }
        pos = op + off as usize;
    }
    found
        .into_iter()
        .find(|(id, n, _)| groups.get(id).is_some_and(|g| g == group) && n == name)
        .map(|(_, _, op)| op)
}

/// subject01's walk, static and ground reactions copied into `dir` with every `R.`/`L.`
/// marker renamed `Right_`/`Left_` (a naming no shipped protocol has): the walk's path.
pub fn renamed_subject01(dir: &std::path::Path) -> Option<PathBuf> {
    let src = shared_trials()?.join("opensim-subject01");
    std::fs::create_dir_all(dir).unwrap();
    for f in ["subject01_walk1.trc", "subject01_static.trc"] {
        let text = std::fs::read_to_string(src.join(f)).unwrap();
        let out: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i == 3 {
                    l.split('\t')
                        .map(|c| {
                            if let Some(rest) = c.strip_prefix("R.") {
                                format!("Right_{rest}")
                            } else if let Some(rest) = c.strip_prefix("L.") {
                                format!("Left_{rest}")
                            } else {
                                c.to_string()
                            }
                        })
                        .collect::<Vec<_>>()
                        .join("\t")
                } else {
                    l.to_string()
                }
            })
            .collect();
        std::fs::write(dir.join(f), out.join("\n") + "\n").unwrap();
    }
    std::fs::copy(src.join("subject01_walk1_grf.mot"), dir.join("subject01_walk1_grf.mot")).unwrap();
    Some(dir.join("subject01_walk1.trc"))
}

/// A CSV's header and rows as text (panics naming the file when it cannot be read).
pub fn csv_rows(p: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let h = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(str::to_string).collect())
        .collect();
    (h, rows)
}
