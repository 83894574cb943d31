//! SAGA animation files: gaitlab's plain, versioned text layout for the SAGA viewer (SAGA's
//! own input format is not published). The layout is specified in docs/saga-format.md; the
//! reader here is the reference implementation and the round-trip test's judge.
//! Numbers are written with Rust's shortest round-trip formatting, so write → read is exact.

use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::pipeline::Results;
use std::fmt::Write as _;
use std::path::Path;

/// Format version written and read.
pub(crate) const VERSION: u32 = 1;

/// A body of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct SagaBody {
    pub key: String,
    pub mass_kg: f64,
    /// Principal moments at the CoM (kg·m²).
    pub inertia: [f64; 3],
    /// Main and second segment dimensions (m; 0 when not defined).
    pub length_m: f64,
    pub width_m: f64,
}

/// A joint of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct SagaJoint {
    pub key: String,
    pub kind: String,
    pub proximal: usize,
    pub distal: usize,
    /// Joint centre in the proximal and in the distal body frame (m).
    pub in_proximal: [f64; 3],
    pub in_distal: [f64; 3],
}

/// A muscle path (points in body frames).
#[derive(Debug, Clone, PartialEq)]
pub struct SagaMuscle {
    pub key: String,
    /// (body index, local point).
    pub points: Vec<(usize, [f64; 3])>,
}

/// One frame: body poses (CoM position, Euler parameters e0..e3) and, with muscles, the
/// activation of each muscle (NaN where not solved) and its global path points.
#[derive(Debug, Clone, PartialEq)]
pub struct SagaFrame {
    pub time_s: f64,
    pub cycle_pct: f64,
    pub poses: Vec<([f64; 3], [f64; 4])>,
    pub activations: Vec<f64>,
    pub muscle_points: Vec<Vec<[f64; 3]>>,
}

/// A SAGA file.
#[derive(Debug, Clone, PartialEq)]
pub struct SagaFile {
    pub version: u32,
    pub trial: String,
    pub rate_hz: f64,
    pub bodies: Vec<SagaBody>,
    pub joints: Vec<SagaJoint>,
    pub muscles: Vec<SagaMuscle>,
    /// Cost the activations come from ("" without muscles).
    pub activation_source: String,
    pub frames: Vec<SagaFrame>,
}

fn v3(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Build the SAGA content of a run (needs the kinematics).
pub fn from_results(trial: &str, r: &Results) -> Option<SagaFile> {
    let m = r.motion.as_ref()?;
    let model = &m.calibrated.model;
    let t = &model.tables;
    let bodies = t
        .segments
        .iter()
        .zip(&model.bodies)
        .map(|(s, b)| SagaBody {
            key: s.key.clone(),
            mass_kg: b.mass_kg,
            inertia: v3(&b.inertia),
            length_m: s.length_m * b.length_factor,
            width_m: s.length2_m.unwrap_or(0.0) * b.length_factor,
        })
        .collect();
    let joints = t
        .joints
        .iter()
        .zip(&model.joint_centres)
        .map(|(j, (si, sj))| SagaJoint {
            key: j.key.clone(),
            kind: format!("{:?}", j.ty).to_lowercase(),
            proximal: j.proximal,
            distal: j.distal,
            in_proximal: v3(si),
            in_distal: v3(sj),
        })
        .collect();
    let set = r.muscles.as_ref().map(|g| &g.set.muscles[..]).unwrap_or(&[]);
    let muscles: Vec<SagaMuscle> = set
        .iter()
        .map(|mu| SagaMuscle {
            key: mu.key.clone(),
            points: mu.points.iter().map(|p| (p.body, v3(&p.local))).collect(),
        })
        .collect();
    let so = r.optimization.first();
    let frames = m
        .solutions
        .iter()
        .enumerate()
        .map(|(n, s)| SagaFrame {
            time_s: m.times[n],
            cycle_pct: m.cycle_pct[n],
            poses: s
                .q
                .poses
                .iter()
                .map(|p| (v3(&p.r), [p.p.0[0], p.p.0[1], p.p.0[2], p.p.0[3]]))
                .collect(),
            activations: match (so, muscles.is_empty()) {
                (Some(so), false) => so.frames[n].activations.clone(),
                _ => Vec::new(),
            },
            muscle_points: set
                .iter()
                .map(|mu| {
                    mu.points
                        .iter()
                        .map(|p| v3(&s.q.poses[p.body].point(&p.local)))
                        .collect()
                })
                .collect(),
        })
        .collect();
    Some(SagaFile {
        version: VERSION,
        trial: trial.to_string(),
        rate_hz: r.prepared.rate_hz,
        bodies,
        joints,
        muscles,
        activation_source: so.map(|s| s.cost.key().to_string()).unwrap_or_default(),
        frames,
    })
}

fn nums(out: &mut String, v: &[f64]) {
    for x in v {
        let _ = write!(out, " {x:?}");
    }
}

/// Serialise (see docs/saga-format.md).
pub fn to_text(f: &SagaFile) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "SAGA {}", f.version);
    let _ = writeln!(
        o,
        "# gaitlab {} — layout: docs/saga-format.md; SI units, ISB axes (X anterior, Y up, Z right)",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(o, "trial {}", f.trial.replace(char::is_whitespace, "_"));
    let _ = writeln!(o, "rate_hz {:?}", f.rate_hz);
    let _ = writeln!(o, "bodies {}", f.bodies.len());
    for b in &f.bodies {
        let _ = write!(o, "body {}", b.key);
        nums(
            &mut o,
            &[
                b.mass_kg,
                b.inertia[0],
                b.inertia[1],
                b.inertia[2],
                b.length_m,
                b.width_m,
            ],
        );
        o.push('\n');
    }
    let _ = writeln!(o, "joints {}", f.joints.len());
    for j in &f.joints {
        let _ = write!(o, "joint {} {} {} {}", j.key, j.kind, j.proximal, j.distal);
        nums(&mut o, &j.in_proximal);
        nums(&mut o, &j.in_distal);
        o.push('\n');
    }
    let _ = writeln!(
        o,
        "muscles {} {}",
        f.muscles.len(),
        if f.activation_source.is_empty() {
            "-"
        } else {
            &f.activation_source
        }
    );
    for m in &f.muscles {
        let _ = write!(o, "muscle {} {}", m.key, m.points.len());
        for (b, p) in &m.points {
            let _ = write!(o, " {b}");
            nums(&mut o, p);
        }
        o.push('\n');
    }
    let _ = writeln!(o, "frames {}", f.frames.len());
    for fr in &f.frames {
        let _ = write!(o, "frame");
        nums(&mut o, &[fr.time_s, fr.cycle_pct]);
        o.push('\n');
        for (r, p) in &fr.poses {
            let _ = write!(o, "pose");
            nums(&mut o, r);
            nums(&mut o, p);
            o.push('\n');
        }
        if !f.muscles.is_empty() {
            let _ = write!(o, "activation");
            nums(&mut o, &fr.activations);
            o.push('\n');
            for pts in &fr.muscle_points {
                let _ = write!(o, "path");
                for p in pts {
                    nums(&mut o, p);
                }
                o.push('\n');
            }
        }
    }
    o.push_str("end\n");
    o
}

/// Write a SAGA file atomically.
pub fn write(path: &Path, f: &SagaFile) -> Result<()> {
    crate::io::atomic_write(path, to_text(f).as_bytes())
}

struct Lines<'a> {
    path: &'a Path,
    it: std::iter::Peekable<std::iter::Enumerate<std::str::Lines<'a>>>,
    line: usize,
}

impl<'a> Lines<'a> {
    fn next(&mut self, keyword: &str) -> Result<Vec<&'a str>> {
        loop {
            let Some((i, l)) = self.it.next() else {
                return Err(Error::format(self.path, "end of file", format!("expected '{keyword}'")));
            };
            self.line = i + 1;
            let l = l.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let mut w: Vec<&str> = l.split_whitespace().collect();
            if w[0] != keyword {
                return Err(self.bad(format!("expected '{keyword}', found '{}'", w[0])));
            }
            w.remove(0);
            return Ok(w);
        }
    }
    fn bad(&self, msg: impl Into<String>) -> Error {
        Error::format(self.path, format!("line {}", self.line), msg)
    }
    fn f(&self, s: &str) -> Result<f64> {
        s.parse().map_err(|_| self.bad(format!("'{s}' is not a number")))
    }
    fn u(&self, s: &str) -> Result<usize> {
        s.parse().map_err(|_| self.bad(format!("'{s}' is not a count")))
    }
    fn num_of(&mut self, keyword: &str) -> Result<f64> {
        let w = self.next(keyword)?;
        self.f(w.first().copied().unwrap_or(""))
    }
    fn count_of(&mut self, keyword: &str) -> Result<usize> {
        let w = self.next(keyword)?;
        self.u(w.first().copied().unwrap_or(""))
    }
    fn nums_of(&mut self, keyword: &str, n: usize) -> Result<Vec<f64>> {
        let w = self.next(keyword)?;
        self.fs(&w, n)
    }
    fn fs(&self, w: &[&str], n: usize) -> Result<Vec<f64>> {
        if w.len() != n {
            return Err(self.bad(format!("expected {n} numbers, found {}", w.len())));
        }
        w.iter().map(|s| self.f(s)).collect()
    }
}

fn a3(v: &[f64]) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

/// Parse a SAGA file (errors name the line).
pub fn parse(path: &Path, text: &str) -> Result<SagaFile> {
    let mut l = Lines {
        path,
        it: text.lines().enumerate().peekable(),
        line: 0,
    };
    let v = l.next("SAGA")?;
    let version = v.first().map(|s| l.u(s)).transpose()?.unwrap_or(0) as u32;
    if version != VERSION {
        return Err(l.bad(format!(
            "SAGA format version {version}; this gaitlab reads version {VERSION}"
        )));
    }
    let trial = l.next("trial")?.join(" ");
    let rate_hz = l.num_of("rate_hz")?;
    let nb = l.count_of("bodies")?;
    let mut bodies = Vec::with_capacity(nb);
    for _ in 0..nb {
        let w = l.next("body")?;
        let x = l.fs(&w[1..], 6)?;
        bodies.push(SagaBody {
            key: w[0].to_string(),
            mass_kg: x[0],
            inertia: [x[1], x[2], x[3]],
            length_m: x[4],
            width_m: x[5],
        });
    }
    let nj = l.count_of("joints")?;
    let mut joints = Vec::with_capacity(nj);
    for _ in 0..nj {
        let w = l.next("joint")?;
        if w.len() != 10 {
            return Err(l.bad("a joint line has key, kind, proximal, distal and 6 numbers"));
        }
        let x = l.fs(&w[4..], 6)?;
        joints.push(SagaJoint {
            key: w[0].into(),
            kind: w[1].into(),
            proximal: l.u(w[2])?,
            distal: l.u(w[3])?,
            in_proximal: a3(&x[..3]),
            in_distal: a3(&x[3..]),
        });
    }
    let w = l.next("muscles")?;
    let nm = l.u(w.first().copied().unwrap_or(""))?;
    let activation_source = match w.get(1) {
        Some(&"-") | None => String::new(),
        Some(s) => s.to_string(),
    };
    let mut muscles = Vec::with_capacity(nm);
    for _ in 0..nm {
        let w = l.next("muscle")?;
        let np = l.u(w.get(1).copied().unwrap_or(""))?;
        if w.len() != 2 + 4 * np {
            return Err(l.bad(format!("muscle {} should list {np} points as body x y z", w[0])));
        }
        let mut points = Vec::with_capacity(np);
        for k in 0..np {
            let c = &w[2 + 4 * k..6 + 4 * k];
            points.push((l.u(c[0])?, a3(&l.fs(&c[1..], 3)?)));
        }
        muscles.push(SagaMuscle {
            key: w[0].into(),
            points,
        });
    }
    let nf = l.count_of("frames")?;
    let mut frames = Vec::with_capacity(nf);
    for _ in 0..nf {
        let w = l.nums_of("frame", 2)?;
        let mut poses = Vec::with_capacity(nb);
        for _ in 0..nb {
            let x = l.nums_of("pose", 7)?;
            poses.push((a3(&x[..3]), [x[3], x[4], x[5], x[6]]));
        }
        let (mut activations, mut muscle_points) = (Vec::new(), Vec::new());
        if nm > 0 {
            activations = l.nums_of("activation", nm)?;
            for m in &muscles {
                let x = l.nums_of("path", 3 * m.points.len())?;
                muscle_points.push(x.chunks(3).map(a3).collect());
            }
        }
        frames.push(SagaFrame {
            time_s: w[0],
            cycle_pct: w[1],
            poses,
            activations,
            muscle_points,
        });
    }
    l.next("end")?;
    Ok(SagaFile {
        version,
        trial,
        rate_hz,
        bodies,
        joints,
        muscles,
        activation_source,
        frames,
    })
}

/// Read a SAGA file.
pub fn read(path: &Path) -> Result<SagaFile> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_DATA_BYTES)?;
    parse(path, &text)
}
