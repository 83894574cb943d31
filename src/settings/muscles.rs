//! `[muscles]`: the muscle model — paths, curves, calibration, strength, tendons, legs.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Muscle-model settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MuscleSettings {
    /// Factor on every F0 (active and passive). The thesis needed 2 to solve every frame
    /// without reserves. Default 1.
    pub f0_scale: f64,
    /// Maximum contraction velocity in optimal fibre lengths per second (L̇0 = k L0). Default 15.
    pub max_velocity_l0_per_s: f64,
    /// Multiply the activation row by cos α (tendon force = fibre force · cos α); the thesis'
    /// Eq. 5.12 omits it. Default on.
    pub pennation_in_row: bool,
    /// Apply the passive element as a known force. Default on.
    pub passive: bool,
    /// Fibre-length range L_m/L0 accepted in the standing reference posture; outside it the
    /// tendon length absorbs the difference (see `muscle::scaling`). Default 0.7–1.0
    /// (no passive tension standing: the passive element starts at L0);
    /// (0, 100) reproduces the thesis' Eq. 5.16 literally.
    pub standing_fibre_range: (f64, f64),
    /// Muscle paths and parameters (see [`PathModel`]). Default gait2392.
    pub paths: PathModel,
    /// Force–length, force–velocity and passive curves (see [`Curves`]).
    pub curves: Curves,
    /// Width factor w of the active force–length curve: f_L evaluated at 1 + (L_m/L0 − 1)/w,
    /// the peak kept at L0 (OpenSim's DeGrooteFregly2016Muscle `active_force_width_scale`;
    /// MocoInverse's walking example uses 1.5). Default 1 (the curve as published).
    pub active_width_scale: f64,
    /// How L0 and L_T are fitted to the subject (see [`Calibration`]).
    pub calibration: Calibration,
    /// The band of normalised fibre lengths L_m/L0 that `calibration = bounded` keeps every
    /// muscle inside over the walking range of motion (data/model/walking_range.csv).
    /// Default 0.55–1.5: where the active force–length curve of every curve set keeps at
    /// least a third of F0 (Thelen 2003: 0.67 at 0.55, 0.61 at 1.5; De Groote: 0.35 at 0.55),
    /// with 0.05 L0 to spare below for postures just outside the tabulated range.
    pub walking_fibre_band: (f64, f64),
    /// How F0 follows the subject's size (see [`Strength`]). Default `volume`.
    pub strength: Strength,
    /// Specific tension σ (N/cm²) of `strength = volume`: F0 = σ · volume / L0. Default 60
    /// (Rajagopal et al. 2016, between Arnold et al. 2010's 61 and the 22.5–35 of in-vitro
    /// fibres, which is low for whole muscles in vivo).
    pub specific_tension_n_per_cm2: f64,
    /// Rigid or compliant tendons, frame by frame or over the whole cycle (see [`Tendon`]).
    pub tendon: Tendon,
    /// Tendon strain at F0 (Thelen 2003, gait2392's FmaxTendonStrain). Default 0.033.
    pub tendon_strain_at_f0: f64,
    /// The legs with muscles: `auto` (the analysed stride's 43; default), `right` (the
    /// thesis' 43), `both` (86, the left leg mirrored, keys suffixed `_l`, solved in the same
    /// problem per frame) or `left`.
    pub legs: Legs,
}

/// The legs whose muscles are modelled.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Legs {
    /// The leg of the analysed stride: the right, or the left when the pipeline analyses a
    /// left stride (no complete right one), whose plate stance it then measures. Default.
    #[default]
    Auto,
    Right,
    Both,
    /// The left leg's 43 alone (mirrored, keys suffixed `_l`): for a trial whose plate
    /// stance is the left foot's.
    Left,
}

/// The tendon in static optimization.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tendon {
    /// Inextensible: the fibre takes every change of the musculotendon length (the thesis;
    /// OpenSim's static optimization).
    #[default]
    Rigid,
    /// Thelen (2003) tendon, solved as a fixed point over the cycle: the previous pass's
    /// tendon forces stretch the tendons, the stretch and its rate (central differences in
    /// time) shorten and slow the fibres, the frames are solved again; until the tendon
    /// forces change by < 1 % of each F0 (at most 30 passes, reported). A long tendon then
    /// takes the fast shortening of push-off, as in vivo. The whole-cycle solve runs the same
    /// fixed point, one whole-cycle solve per pass (at most 12).
    Compliant,
}

/// Maximum isometric forces of the subject.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strength {
    /// F0 × (m / m_ref)^(2/3), m_ref the reference model's mass
    /// (data/model/muscle_reference.csv: gait2392's 75.16 kg): geometric similarity — force
    /// goes with cross-sectional area, area with length², mass with length³ (Hof 1996, Gait
    /// Posture 4:222–223). A heavier subject's muscles are stronger.
    Mass,
    /// The reference model's F0 whatever the subject (the thesis).
    None,
    /// F0 = σ V / L0 from the subject's muscle volumes: Handsfield et al. (2014)'s MRI
    /// regressions of each muscle's volume on the total lower-limb volume, itself
    /// 47 · mass · height + 1285 cm³ (data/model/muscle_volumes.csv,
    /// muscle_volume_total.csv), a group's volume shared among the model's muscles of the
    /// group in proportion to their reference volumes F0·L0; σ = `specific_tension_n_per_cm2`
    /// and L0 the subject's calibrated optimal fibre length. As Rajagopal et al. (2016)
    /// built their model's strengths: gait2392's come from cadavers (Friederich & Brand 1990)
    /// and are weak, its plantarflexors about half of the young adults' MRI volumes. The
    /// passive curve keeps the reference model's F0 scaled as `mass`: a stronger passive
    /// quadriceps alone would hold the swinging knee (vastus lateralis 330 N at 70 % of the
    /// Rajagopal stride, ≈ 15 N·m), which the hamstrings then had to cancel. Default.
    #[default]
    Volume,
}

/// Optimal fibre and tendon slack lengths of the subject.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Calibration {
    /// `modenese`, then every muscle's fibre-length range over the walking range of motion
    /// kept inside `walking_fibre_band` by the smallest change of LT (and L0 when the range
    /// is wider than the band; `muscle::calibration::bound_to_walking`). Default.
    #[default]
    Bounded,
    /// Keep gait2392's normalised fibre lengths over a range of motion (Modenese et al.
    /// 2016; `muscle::calibration`) wherever they are; gait2392 paths only (the
    /// thesis paths have no reference range and fall back to `standing`, as `bounded` does).
    Modenese,
    /// The thesis' Eq. 5.16 in the standing posture, the tendon adjusted when the standing
    /// fibre lies outside `standing_fibre_range`.
    Standing,
}

/// Which muscle paths (and their parameters) a run uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathModel {
    /// The thesis' Table 5.1 (fixed points, its patellar-ligament points on the tibia), as
    /// corrected in data/model/CORRECTIONS.md: kept to reproduce the thesis.
    Thesis,
    /// Delp (1990) / gait2392: knee-dependent quadriceps insertions, conditional via points,
    /// and gait2392's muscle parameters, in the thesis' segment frames
    /// (data/model/muscles_gait2392.csv, tools/make_gait2392_paths.py). Default.
    #[default]
    Gait2392,
}

/// The Hill curves.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Curves {
    /// Kaplan (2000), the thesis' Eqs. 5.9–5.11: a quartic-exponential force–length peaking
    /// at 0.95 L0, an arctan force–velocity up to `max_velocity_l0_per_s`, a cubic passive
    /// element reaching 2 F0 at 1.63 L0.
    Kaplan,
    /// Thelen (2003) with gait2392's constants: Gaussian force–length (KshapeActive 0.5),
    /// exponential passive (KshapePassive 4, 0.6 strain at F0), Hill force–velocity
    /// (Af 0.3, Flen 1.8) at 10 L0/s. Default: gait2392's own curves, and on the shared
    /// trials the fewest reserves and saturated muscles and the best EMG timing of the three.
    #[default]
    Thelen2003,
    /// De Groote et al. (2016): three-Gaussian force–length, the same exponential passive
    /// curve (kPE 4, e0 0.6), the log-sinh force–velocity fit at 10 L0/s.
    Degroote2016,
}

impl Default for MuscleSettings {
    fn default() -> Self {
        MuscleSettings {
            f0_scale: 1.0,
            max_velocity_l0_per_s: 15.0,
            pennation_in_row: true,
            passive: true,
            standing_fibre_range: (0.7, 1.0),
            paths: PathModel::Gait2392,
            curves: Curves::Thelen2003,
            active_width_scale: 1.0,
            calibration: Calibration::Bounded,
            walking_fibre_band: (0.55, 1.5),
            strength: Strength::Volume,
            specific_tension_n_per_cm2: 60.0,
            tendon: Tendon::Rigid,
            tendon_strain_at_f0: 0.033,
            legs: Legs::Auto,
        }
    }
}

impl MuscleSettings {
    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        if !(self.f0_scale > 0.0 && self.f0_scale <= 100.0) {
            return Err(Error::setting("muscles.f0_scale", "must be in (0, 100]"));
        }
        if !(self.active_width_scale >= 0.5 && self.active_width_scale <= 4.0) {
            return Err(Error::setting("muscles.active_width_scale", "must be in [0.5, 4]"));
        }
        if !(self.max_velocity_l0_per_s > 0.0) {
            return Err(Error::setting("muscles.max_velocity_l0_per_s", "must be > 0"));
        }
        let (lo, hi) = self.standing_fibre_range;
        if !(lo >= 0.0 && hi > lo) {
            return Err(Error::setting(
                "muscles.standing_fibre_range",
                "expected two numbers 0 ≤ low < high",
            ));
        }
        if !(self.specific_tension_n_per_cm2 > 0.0 && self.specific_tension_n_per_cm2 <= 200.0) {
            return Err(Error::setting(
                "muscles.specific_tension_n_per_cm2",
                "must be in (0, 200] N/cm²",
            ));
        }
        if !(self.tendon_strain_at_f0 > 0.0 && self.tendon_strain_at_f0 < 0.2) {
            return Err(Error::setting("muscles.tendon_strain_at_f0", "must be in (0, 0.2)"));
        }
        let (lo, hi) = self.walking_fibre_band;
        if !(lo > 0.0 && hi > lo + 0.1) {
            return Err(Error::setting(
                "muscles.walking_fibre_band",
                "expected two numbers 0 < low < high − 0.1 (L_m/L0)",
            ));
        }
        Ok(())
    }
}
