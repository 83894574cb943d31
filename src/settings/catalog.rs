//! The settings offered as command-line flags and TUI fields: one row each, naming its TOML
//! path. The flag is the path's last word with hyphens (an EMG setting's prefixed `emg-`),
//! the TUI shows the same word, the manifest writes the path (or its last word alone where
//! that is unique); the default is the struct's, never restated here. Any other setting is
//! reached by `--set PATH=VALUE` or a settings file.

/// One setting offered as a flag (and a TUI field when `tui`).
#[derive(Debug, Clone, Copy)]
pub struct Item {
    /// TOML path, e.g. "signal.marker_cutoff_hz".
    pub path: &'static str,
    /// The long flag without "--" (also the TUI's label).
    pub flag: &'static str,
    /// Other spellings that keep working (older flags).
    pub aliases: &'static [&'static str],
    /// The words a choice takes (empty: a number, or on/off).
    pub choices: &'static [&'static str],
    /// One line for `--help` (the default is appended from the settings' own).
    pub help: &'static str,
    /// A field of the TUI's settings pane.
    pub tui: bool,
    /// A switch: the bare flag sets it on (`--svg`); otherwise the flag takes a value.
    pub switch: bool,
}

const fn item(path: &'static str, flag: &'static str, help: &'static str) -> Item {
    Item {
        path,
        flag,
        aliases: &[],
        choices: &[],
        help,
        tui: true,
        switch: false,
    }
}

const fn choice(path: &'static str, flag: &'static str, choices: &'static [&'static str], help: &'static str) -> Item {
    Item {
        choices,
        ..item(path, flag, help)
    }
}

/// Every setting with a flag, in the TUI's order.
pub const ITEMS: &[Item] = &[
    Item {
        aliases: &["marker-cutoff"],
        ..item(
            "signal.marker_cutoff_hz",
            "marker-cutoff-hz",
            "Marker low-pass cut-off in Hz, or \"none\" (the thesis used 4)",
        )
    },
    Item {
        aliases: &["force-cutoff"],
        ..item(
            "signal.force_cutoff_hz",
            "force-cutoff-hz",
            "Force low-pass cut-off in Hz, or \"none\"",
        )
    },
    Item {
        tui: false,
        ..choice(
            "signal.cutoff_convention",
            "cutoff-convention",
            &["matlab", "winter"],
            "Cut-off of the two-pass filter: matlab (each pass at the cut-off, as the thesis) or winter (−3 dB at the cut-off)",
        )
    },
    choice(
        "optimization.cost",
        "cost",
        &["none", "sinmf", "ciams", "both"],
        "Static-optimization cost: none, sinmf (sum of squares, of activations by default: see --sinmf-forces), ciams (sum of cubed muscle stresses, Crowninshield & Brand 1981: the thesis' Eq. 5.20) or both",
    ),
    choice(
        "muscles.paths",
        "paths",
        &["gait2392", "thesis"],
        "Muscle paths and parameters: gait2392 (Delp 1990: knee-dependent quadriceps insertions, conditional via points) or thesis (Table 5.1)",
    ),
    choice(
        "muscles.curves",
        "curves",
        &["thelen2003", "degroote2016", "kaplan"],
        "Hill curves: thelen2003, degroote2016 or kaplan (the thesis')",
    ),
    choice(
        "muscles.calibration",
        "calibration",
        &["bounded", "modenese", "standing"],
        "Optimal fibre and tendon lengths: bounded (modenese, then fibres kept within 0.55–1.5 L0 over the walking range), modenese (gait2392's fibre lengths over a range of motion) or standing (the thesis' Eq. 5.16)",
    ),
    choice(
        "muscles.strength",
        "strength",
        &["volume", "mass", "none"],
        "F0 of the subject: volume (σ × MRI volume / L0, Handsfield 2014), mass (× (mass / reference)^(2/3)) or none (the reference model's, as the thesis)",
    ),
    choice(
        "muscles.tendon",
        "tendon",
        &["rigid", "compliant"],
        "Tendons in static optimization: rigid (the thesis, OpenSim's SO) or compliant (Thelen 2003, a fixed point over the cycle)",
    ),
    choice(
        "kinematics.model",
        "model",
        &["both", "multibody", "segments"],
        "Models: both (the thesis' multibody model and Plug-in Gait's independent segments), multibody or segments",
    ),
    choice(
        "kinematics.segment_markers",
        "segment-markers",
        &["auto", "raw", "filtered"],
        "Markers of the independent segments: auto (as recorded when the capture carries the vendor's outputs, else filtered), raw or filtered",
    ),
    choice(
        "kinematics.segment_constants",
        "segment-constants",
        &["subject", "vendor"],
        "Tibial torsion and foot offsets of the independent segments: subject (its values, else read back from the vendor's segment axes) or vendor (those axes' first)",
    ),
    choice(
        "kinematics.knee",
        "knee",
        &["sliding", "hinge"],
        "Knee centre: sliding (gait2392's) or hinge (the thesis')",
    ),
    Item {
        aliases: &["muscles"],
        ..choice(
            "muscles.legs",
            "legs",
            &["auto", "right", "both", "left"],
            "Legs with muscles: auto (the analysed stride's 43), right, both (86; left columns suffixed _l) or left",
        )
    },
    choice(
        "optimization.sinmf_forces",
        "sinmf-forces",
        &["volume", "activation", "normalised", "absolute"],
        "What SINMF squares: volume (Σ (V/V̄) a², activations weighted by muscle volume; default), activation (Σ a², as OpenSim), normalised (Σ (F/F0)²) or absolute (Σ F² in N, the thesis' Eq. 5.19)",
    ),
    choice(
        "optimization.ankle_dofs",
        "ankle-dofs",
        &["sagittal", "all"],
        "Ankle DOFs the muscles balance: sagittal (the joint carries inversion and axial rotation, as gait2392) or all (the thesis)",
    ),
    choice(
        "optimization.solve",
        "solve",
        &["frames", "cycle"],
        "How the muscles are solved: frames (each frame alone, static optimization: the thesis) or cycle (the whole cycle in one problem with activation dynamics; writes excitations_<cost>.csv)",
    ),
    choice(
        "optimization.cost_variable",
        "cost-variable",
        &["activation", "excitation"],
        "What a whole-cycle SINMF sums the squares of: activation (one exact solve) or excitation (OpenSim MocoInverse's effort: smoother excitations, solved in passes)",
    ),
    choice(
        "optimization.cubic_cone",
        "cubic-cone",
        &["power", "soc"],
        "Cone form of CIAMS' cubic cost: power (one power cone per muscle and frame) or soc (two second-order cones; tried anyway where a whole cycle's power cones stall)",
    ),
    Item {
        switch: true,
        ..item(
            "optimization.emg_informed",
            "emg-informed",
            "Whole-cycle solve pulled toward the EMG: each mapped muscle's excitation tracks its channel's envelope × a fitted per-channel scale",
        )
    },
    Item {
        ..item(
            "optimization.emg_holdout",
            "emg-holdout",
            "EMG-informed validation: a channel name (not tracked, scored from a run that did not see it) or all (every channel held out in turn; report.json emg.<cost>.holdout_mean_on_off)",
        )
    },
    item(
        "muscles.f0_scale",
        "f0-scale",
        "Factor on every maximum isometric force F0",
    ),
    item(
        "optimization.reserves",
        "reserves",
        "Reserve actuators at the hip, knee and ankle (on/off)",
    ),
    item("muscles.passive", "passive", "Passive muscle forces (on/off)"),
    item(
        "muscles.active_width_scale",
        "active-width-scale",
        "Width factor of the active force–length curve about L0 (1: as published; MocoInverse uses 1.5)",
    ),
    item("emg.highpass_hz", "emg-highpass-hz", "EMG band-pass low edge (Hz)"),
    item(
        "emg.lowpass_hz",
        "emg-lowpass-hz",
        "EMG band-pass high edge (Hz), below the EMG's Nyquist frequency",
    ),
    item(
        "emg.envelope_hz",
        "emg-envelope-hz",
        "EMG linear-envelope low-pass (Hz)",
    ),
    item(
        "emg.threshold",
        "emg-threshold",
        "EMG on/off threshold, a fraction of the envelope's peak",
    ),
    choice(
        "emg.onset",
        "emg-onset",
        &["threshold", "hodges_bui"],
        "EMG on/off method: threshold or hodges_bui (Hodges & Bui 1996)",
    ),
    choice(
        "emg.model_filter",
        "emg-model-filter",
        &["envelope", "none"],
        "What the model's activation or excitation goes through before it is compared with the EMG: envelope (the envelope's own low-pass) or none",
    ),
    item(
        "emg.electromechanical_delay_s",
        "emg-electromechanical-delay-s",
        "How long EMG leads the force it makes (s, 0–0.2): an activation is compared with the EMG this much earlier, an excitation less the activation dynamics' mean time constant; 0 compares the same instants",
    ),
    Item {
        tui: false,
        switch: true,
        ..item("export.svg", "svg", "Also write publication figures (figures/*.svg)")
    },
    Item {
        tui: false,
        ..item(
            "export.figure_width_mm",
            "figure-width-mm",
            "Width the figures are printed at, in mm (85: a journal's single column, 174: double): panels reflow to fit with text of at least 7 pt",
        )
    },
    Item {
        tui: false,
        switch: true,
        ..item(
            "export.saga",
            "saga",
            "Also write a SAGA animation file (<trial>.saga, docs/saga-format.md)",
        )
    },
    Item {
        tui: false,
        switch: true,
        ..item(
            "export.sto",
            "sto",
            "Also write OpenSim tables (.mot/.sto), model_points.trc and OpenSim's inputs",
        )
    },
];

/// The catalogue row of `path`.
pub fn by_path(path: &str) -> Option<&'static Item> {
    ITEMS.iter().find(|i| i.path == path)
}

/// What re-runs when a setting changes: a stage of the chain and everything after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Rerun {
    /// Filtering, kinematics and dynamics (and then everything after).
    Everything,
    /// The muscle geometry and the optimization.
    Optimization,
    /// The EMG envelopes and their agreement.
    Emg,
    /// Nothing computed: what is written.
    Export,
}

/// What a change of `path` makes stale (a preset includes the knee, a kinematics setting).
pub fn rerun(path: &str) -> Rerun {
    match path.split('.').next().unwrap_or("") {
        "muscles" | "optimization" => Rerun::Optimization,
        "emg" => Rerun::Emg,
        "export" => Rerun::Export,
        _ => Rerun::Everything,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::layers::{Layer, Layers, Origin, parse_text};

    #[test]
    fn every_flag_is_its_settings_word_and_every_choice_reads() {
        for it in ITEMS {
            let leaf = it.path.rsplit('.').next().unwrap().replace('_', "-");
            let expected = if it.path.starts_with("emg.") {
                format!("emg-{leaf}")
            } else {
                leaf
            };
            assert_eq!(it.flag, expected, "{}", it.path);
            let sample = match (
                it.choices.first(),
                crate::settings::layers::default_text(it.path).as_deref(),
            ) {
                (Some(c), _) => *c,
                (None, Some("on" | "off")) => "on",
                _ => "1",
            };
            assert!(parse_text(it.path, sample).is_ok(), "{}", it.path);
            for c in it.choices {
                let mut l = Layer::new(Origin::Flag, "");
                l.set_text(it.path, c, it.flag).unwrap();
                let e = Layers::new(vec![l]).resolve();
                assert!(e.is_ok(), "{} = {c}: {:?}", it.path, e.err());
            }
        }
    }
}
