//! The chart views of the TUI, in tab order: each knows its title, its short title for
//! narrow terminals and which figure of [`gaitlab::plot`] it shows.

use gaitlab::pipeline::Results;
use gaitlab::plot::{self, Figure};

/// A chart view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Markers,
    Grf,
    Angles,
    Moments,
    Reactions,
    Residuals,
    Activations,
    Forces,
    MomentArms,
    SoStatus,
    Powers,
    /// The capture QA findings, each with its marker zoomed to the finding.
    Qa,
    /// One EMG channel: raw, band-passed, envelope, on bars.
    Emg,
    /// The trials of the list together: mean ± SD of one variable over every cycle of the
    /// included trials, both sides on their own cycles, with the normative band.
    Session,
    /// Every warning of the trial's analysis, wrapped and scrollable.
    Warnings,
}

impl View {
    /// Every view in tab order (keys 1…9, 0 for the first ten; [ ] reach them all).
    pub const ALL: [View; 15] = [
        View::Markers,
        View::Grf,
        View::Angles,
        View::Moments,
        View::Reactions,
        View::Residuals,
        View::Activations,
        View::Forces,
        View::MomentArms,
        View::SoStatus,
        View::Powers,
        View::Qa,
        View::Emg,
        View::Session,
        View::Warnings,
    ];

    /// Tab title.
    pub fn title(self) -> &'static str {
        match self {
            View::Markers => "Markers",
            View::Grf => "GRF",
            View::Angles => "Angles",
            View::Moments => "Moments",
            View::Reactions => "Reactions",
            View::Residuals => "Residuals",
            View::Activations => "Activations",
            View::Forces => "Forces",
            View::MomentArms => "Moment arms",
            View::SoStatus => "SO status",
            View::Powers => "Powers",
            View::Qa => "QA",
            View::Emg => "EMG",
            View::Session => "Session",
            View::Warnings => "Warnings",
        }
    }

    /// Tab title on a narrow terminal.
    pub fn short_title(self) -> &'static str {
        match self {
            View::Markers => "Mark",
            View::Grf => "GRF",
            View::Angles => "Angle",
            View::Moments => "Mom",
            View::Reactions => "React",
            View::Residuals => "Resid",
            View::Activations => "Activ",
            View::Forces => "Force",
            View::MomentArms => "Arms",
            View::SoStatus => "SO",
            View::Powers => "Pow",
            View::Qa => "QA",
            View::Emg => "EMG",
            View::Session => "Sess",
            View::Warnings => "Warn",
        }
    }

    /// Position in the tab order.
    pub fn index(self) -> usize {
        View::ALL.iter().position(|v| *v == self).unwrap_or(0)
    }

    /// The view `steps` tabs away (wrapping).
    pub fn step(self, steps: isize) -> View {
        let n = View::ALL.len() as isize;
        View::ALL[(self.index() as isize + steps).rem_euclid(n) as usize]
    }

    /// Views with a muscle list beside the charts.
    pub fn lists_muscles(self) -> bool {
        matches!(self, View::Activations | View::Forces | View::MomentArms)
    }

    /// Views with a list of QA findings beside the charts.
    pub fn lists_findings(self) -> bool {
        self == View::Qa
    }

    /// Views with a list of EMG channels beside the charts.
    pub fn lists_emg(self) -> bool {
        self == View::Emg
    }

    /// The view over every trial of the list.
    pub fn is_session(self) -> bool {
        self == View::Session
    }

    /// Views with a marker selection.
    pub fn lists_markers(self) -> bool {
        self == View::Markers
    }

    /// The figure of this view: `marker` selects the marker, `muscles` the muscles shown.
    pub fn figure(self, r: &Results, marker: usize, muscles: &[usize]) -> Figure {
        match self {
            View::Markers => plot::marker(r, marker),
            View::Grf => plot::ground_reactions(r),
            View::Angles => plot::joint_angles(r),
            View::Moments => plot::joint_moments(r),
            View::Reactions => plot::joint_reactions(r),
            View::Residuals => plot::residuals(r),
            View::Activations => plot::activations(r, muscles),
            View::Forces => plot::muscle_forces(r, muscles),
            View::MomentArms => plot::moment_arms(r, muscles),
            View::SoStatus => plot::so_status(r),
            View::Powers => plot::joint_powers(r),
            // The finding selected is the `marker` index of this view.
            View::Qa => plot::qa_finding(r, marker),
            // And the EMG channel selected.
            View::Emg => plot::emg(r, marker),
            // The app builds it from every included trial (App::session_figure); here the
            // one trial, `marker` selecting the variable.
            View::Session => plot::session_variable(
                &plot::session_curves(&[("trial", &r.cycles)]),
                None,
                marker,
                "this trial",
            ),
            View::Warnings => plot::warnings(r),
        }
    }
}
