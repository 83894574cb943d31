//! What a trial can give — kinematics, kinetics, muscles — decided once, from the trial, its
//! signal stage and its protocol's measurement, before the stages that cost. `check` prints
//! it as its headline and `run` follows it, so the two never disagree.

use super::{Context, Settings};
use crate::error::Result;
use crate::model::ModelTables;
use crate::protocol::Protocol;
use crate::protocol::measurement::{self, MeasureOutput};
use crate::signal::Prepared;
use crate::trial::subject::SubjectSource;
use crate::trial::{Subject, Trial};
use serde::Serialize;

/// Whether an analysis reaches a stage, and why not.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reach {
    pub can: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub why_not: Option<String>,
}

impl Reach {
    fn yes() -> Reach {
        Reach {
            can: true,
            why_not: None,
        }
    }
    fn no(why: impl Into<String>) -> Reach {
        Reach {
            can: false,
            why_not: Some(why.into()),
        }
    }
}

/// What the trial can give, and the subject values it rests on that no source gave.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Preflight {
    pub kinematics: Reach,
    pub kinetics: Reach,
    pub muscles: Reach,
    /// A static (calibration) trial: the subject stands still, no cycle to analyse.
    pub static_capture: bool,
    /// `key = value (source)` for every estimated or defaulted subject value.
    pub assumptions: Vec<String>,
}

impl Preflight {
    /// The one-line verdict: "can be analysed", "can be analysed with assumptions: …" or
    /// "cannot be analysed: …".
    pub fn headline(&self) -> String {
        match (&self.kinematics.why_not, self.assumptions.is_empty()) {
            (Some(why), _) => format!("cannot be analysed: {why}"),
            (None, true) => "can be analysed".into(),
            (None, false) => format!("can be analysed with assumptions: {}", self.assumptions.join("; ")),
        }
    }
    /// What the analysis gives: "kinematics, kinetics and muscles", or as far as it goes and
    /// why it stops there.
    pub fn gives(&self) -> String {
        match (&self.kinematics.why_not, &self.kinetics.why_not, &self.muscles.why_not) {
            (Some(_), _, _) => "nothing".into(),
            (None, Some(why), _) => format!("kinematics only — no kinetics: {why}"),
            (None, None, Some(why)) => format!("kinematics and kinetics — no muscles: {why}"),
            (None, None, None) => "kinematics, kinetics and muscles".into(),
        }
    }
}

/// The trial at the end of the preflight: what the stages after it start from.
pub(crate) struct Ready {
    pub prepared: Prepared,
    pub protocol: Option<Protocol>,
    /// The protocol's measurement of the analysed frames (None when kinematics cannot run).
    pub measure: Option<MeasureOutput>,
    /// The subject as the analysis uses it: given values, then estimates, each with its source.
    pub subject: Subject,
    pub preflight: Preflight,
    pub signal_ms: f64,
    pub measure_ms: f64,
}

/// Run the signal stage and the protocol's measurement and decide what the trial can give.
/// Errors are those of a trial that cannot even be read through (a protocol file that does
/// not parse, a signal stage that fails); everything else is a [`Reach`] with its reason.
pub(crate) fn run(
    ctx: &Context,
    trial: &Trial,
    settings: &Settings,
    tables: &std::sync::Arc<ModelTables>,
) -> Result<Ready> {
    let t0 = std::time::Instant::now();
    let protocol = trial
        .protocol
        .as_deref()
        .map(|p| Protocol::load(p, tables))
        .transpose()?;
    let prepared = super::prepare_with(ctx, trial, settings, protocol.as_ref())?;
    let signal_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut subject = super::subject_for(ctx, trial, &prepared);
    // Markers that do not travel are a static, whatever events or plates suggest (the walk's
    // ground reactions beside a static TRC, say).
    let static_capture =
        !trial.markers.markers.is_empty() && crate::trial::probe::Stillness::of(&trial.markers).is_static();
    let t1 = std::time::Instant::now();
    let (kinematics, measure) = match (&protocol, &prepared.cycle) {
        _ if static_capture => (
            Reach::no(
                "a static (calibration) trial: the subject stands still, there is no gait cycle — it calibrates the walks paired with it",
            ),
            None,
        ),
        (None, _) => (
            Reach::no(match measurement::detect_protocol(trial, tables) {
                Err(e) => e.to_string(),
                Ok(m) => format!(
                    "no marker protocol named (its markers fit {}: --protocol {})",
                    m.protocol, m.protocol
                ),
            }),
            None,
        ),
        (Some(_), None) => (
            Reach::no("no gait cycle or stance on a plate found (see the warnings; [cycle] or --cycle gives one)"),
            None,
        ),
        (Some(p), Some(_)) => {
            let measured = prepared.cycle_frames().and_then(|(frames, _)| {
                measurement::stage(ctx, trial, &prepared, p, tables, &settings.signal, &frames)
            });
            match measured {
                Ok(mo) => {
                    take_measurements(&mut subject, &mo);
                    (Reach::yes(), Some(mo))
                }
                Err(e) => (Reach::no(e.to_string()), None),
            }
        }
    };
    let measure_ms = t1.elapsed().as_secs_f64() * 1e3;
    let kinetics = if !kinematics.can {
        Reach::no("no kinematics")
    } else if prepared.plates.is_empty() {
        Reach::no("no force data")
    } else if subject.mass_kg.is_none() {
        Reach::no(
            "subject mass unknown and no plate gives it (give [subject] mass_kg, --mass or the TUI's subject pane)",
        )
    } else {
        Reach::yes()
    };
    let muscles = if kinetics.can {
        Reach::yes()
    } else {
        Reach::no("no kinetics")
    };
    let assumptions = assumptions(&subject);
    Ok(Ready {
        prepared,
        protocol,
        measure,
        subject,
        preflight: Preflight {
            kinematics,
            kinetics,
            muscles,
            static_capture,
            assumptions,
        },
        signal_ms,
        measure_ms,
    })
}

/// The protocol's subject values (given, measured on the static, estimated) into the
/// subject, with their sources.
fn take_measurements(subject: &mut Subject, mo: &MeasureOutput) {
    for m in &mo.subject_measured {
        let name = match &m.side {
            Some(side) => format!("{}.{side}", m.key),
            None => m.key.clone(),
        };
        let source = match m.source.as_str() {
            "default" => SubjectSource::Default,
            s => SubjectSource::Estimated(s.trim_start_matches("estimated:").to_string()),
        };
        subject.sources.insert(name, source);
    }
    subject.anthropometry = mo.subject;
}

/// `key = value (source)` for the subject values no source gave.
fn assumptions(subject: &Subject) -> Vec<String> {
    use crate::trial::subject::Key;
    Key::all()
        .into_iter()
        .filter_map(|k| {
            let source = subject.sources.get(&k.name())?;
            if !matches!(source, SubjectSource::Estimated(_) | SubjectSource::Default) {
                return None;
            }
            let v = k.get(subject)?;
            Some(format!(
                "{} = {} ({source})",
                k.name(),
                crate::trial::subject::shown(k, v)
            ))
        })
        .collect()
}
