//! EMG (issue 14): import (ANC, C3D, CSV), the envelope against scipy, mapping, agreement
//! with the activations, outputs and display.

mod common;

use common::shared_trials;

/// The envelope pipeline equals scipy's (band-pass `butter(2, [20, 450])` + `filtfilt`,
/// rectification, low-pass `butter(2, 6)` + `filtfilt`) to 1e-9 of the signal's peak on the
/// fixture tools/emg_scipy_fixture.py wrote with scipy 1.17.
#[test]
fn the_envelope_equals_scipy() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/emg/scipy_envelope.csv"))
        .unwrap();
    let rows: Vec<[f64; 3]> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("raw"))
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(rows.len(), 3000);
    let raw: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let (band, env) = gaitlab::emg::envelope(&raw, 2000.0, &gaitlab::emg::EmgSettings::default()).unwrap();
    for (k, (ours, col)) in [(&band, 1), (&env, 2)].into_iter().enumerate() {
        let peak = rows.iter().map(|r| r[col].abs()).fold(0.0, f64::max);
        let err = ours.iter().zip(&rows).map(|(a, r)| (a - r[col]).abs()).fold(0.0, f64::max);
        assert!(err <= 1e-9 * peak, "{}: max error {err:e} of peak {peak:e}", ["band", "envelope"][k]);
    }
}

#[test]
fn the_rajagopal_anc_reads_with_its_ten_emg_channels_in_volts() {
    let Some(shared) = shared_trials() else { return };
    let d = gaitlab::trial::anc::read(&shared.join("opensim-rajagopal-walk/emg_walk_raw.anc")).unwrap();
    assert_eq!((d.bit_depth, d.bipolar, d.channels.len()), (16, true, 28));
    let names: Vec<&str> = d.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        &names[18..],
        ["SOL", "GAS", "TA", "MH", "BF", "VL", "VM", "RF", "GMAX", "GMED"]
    );
    let sol = &d.channels[18];
    assert_eq!(
        (sol.rate_hz, sol.values_v.len()),
        (2000.0, 4780),
        "README: 4780 samples at 2 kHz"
    );
    // The first SOL sample is −197 counts at ±2500 mV, 16 bits.
    assert!((sol.values_v[0] - (-197.0 * 2.5 / 32768.0)).abs() < 1e-15);
    // MH's range is 1000 mV: its first sample, 463 counts.
    assert!((d.channels[21].values_v[0] - 463.0 * 1.0 / 32768.0).abs() < 1e-15);
}

/// Every EMG channel of the Rajagopal trial maps to model muscles by its name, the force
/// channels do not, and each envelope is finite, non-negative where it matters and peaks
/// inside the record.
#[test]
fn the_rajagopal_channels_map_and_their_envelopes_are_sound() {
    let Some(shared) = shared_trials() else { return };
    let d = gaitlab::trial::anc::read(&shared.join("opensim-rajagopal-walk/emg_walk_raw.anc")).unwrap();
    let s = gaitlab::emg::EmgSettings::default();
    let mut mapped = 0;
    for c in &d.channels {
        let m = gaitlab::emg::default_muscles(&c.name).unwrap();
        if c.name.starts_with('F') || c.name.starts_with('M') && c.name.len() == 3 && c.name != "MH" {
            assert!(m.is_none(), "{} is a plate channel", c.name);
            continue;
        }
        let (muscles, _) = m.unwrap_or_else(|| panic!("{} maps", c.name));
        assert!(!muscles.is_empty());
        mapped += 1;
        let (band, env) = gaitlab::emg::envelope(&c.values_v, c.rate_hz, &s).unwrap();
        assert!(band.iter().chain(&env).all(|v| v.is_finite()), "{}", c.name);
        let peak = env.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            peak > 0.0 && env.iter().all(|v| *v > -0.05 * peak),
            "{}: the envelope of a rectified signal",
            c.name
        );
    }
    assert_eq!(mapped, 10);
}

fn rajagopal() -> Option<gaitlab::trial::Trial> {
    shared_trials()?;
    let m = common::fixture("opensim-rajagopal-walk.toml");
    Some(gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap())
}

/// The manifest's `[emg]` through a run: every channel maps by its name, both costs get
/// the agreement of all ten, and the envelope and agreement tables are written.
#[test]
fn a_run_with_emg_reports_the_agreement_for_both_costs() {
    let Some(t) = rajagopal() else { return };
    let mut s = gaitlab::pipeline::Settings::for_trial(&t);
    s.optimization.cost = gaitlab::optim::CostChoice::Both;
    let r = gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &t, &s).unwrap();
    let e = r.emg.as_ref().expect("EMG analysed");
    assert_eq!(e.channels.len(), 10);
    assert!(e.channels.iter().all(|c| c.mapped_by == "name"));
    assert_eq!(e.agreement.len(), 2);
    for a in &e.agreement {
        assert_eq!(a.agreement.len(), 10, "{}", a.cost);
        assert!(
            a.agreement
                .iter()
                .all(|g| (0.0..=1.0).contains(&g.on_off) && g.r.abs() <= 1.0)
        );
        assert!(a.mean_on_off.is_finite());
    }
    let out = std::env::temp_dir().join(format!("gaitlab-emg-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    gaitlab::export::tables::write_dynamics(&out, &r).unwrap();
    gaitlab::export::tables::write_report(&out, &t, &r).unwrap();
    for f in [
        "emg_envelopes.csv",
        "emg_agreement_sinmf.csv",
        "emg_agreement_ciams.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for cost in ["sinmf", "ciams"] {
        let a = &report["emg"][cost];
        assert!(
            a["mean_on_off"].is_number() && a["agreement"][0]["onset_lag_s"].is_number(),
            "{a}"
        );
    }
    assert!(
        report["emg"]["channels"].as_array().unwrap().len() == 10 && report["emg"]["settings"]["threshold"] == 0.25
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Bad EMG input is refused with what is wrong: a mapping to an unknown muscle names it; a
/// recording shorter than the cycle gives both time ranges; the run goes on without EMG.
#[test]
fn bad_emg_input_is_named() {
    let Some(t) = rajagopal() else { return };
    let s = gaitlab::pipeline::Settings::for_trial(&t);
    let run =
        |t: &gaitlab::trial::Trial| gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), t, &s).unwrap();
    let mut bad = t.clone();
    bad.emg
        .as_mut()
        .unwrap()
        .mapping
        .insert("SOL".into(), vec!["soleus_typo".into()]);
    let r = run(&bad);
    let w = r.warning_messages().join("\n");
    assert!(
        r.emg.is_none() && w.contains("'soleus_typo', which is not a model muscle"),
        "{w}"
    );
    let mut short = t.clone();
    for c in short.emg.as_mut().unwrap().channels.iter_mut() {
        c.values_v.truncate(1000); // 0.5 s of EMG
    }
    let r = run(&short);
    let w = r.warning_messages().join("\n");
    assert!(
        w.contains("covers 0.000–0.499 s, the analysed cycle 0.270–1.410 s"),
        "{w}"
    );
    assert!(r.dynamics.is_some(), "the run went on");
}

/// The Vicon full-body capture's EMG is read from the C3D's analog channels (the manifest's
/// `[emg]` without a file): the right-leg channels map by name and are compared, the left
/// ones are set aside, the footswitch-like "Pin" channels stay unmapped.
#[test]
fn the_vicon_emg_comes_from_the_c3d_analog_channels() {
    if shared_trials().is_none() {
        return;
    }
    let m = common::fixture("c3d-vicon-pig-fullbody-lower.toml");
    let t =
        gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap();
    let rec = t.emg.as_ref().expect("EMG read");
    assert!(rec.channels.iter().any(|c| c.name == "R_TA") && rec.channels.iter().all(|c| !c.name.starts_with('F')));
    let r = gaitlab::pipeline::run_in(
        &gaitlab::context::Context::silent(),
        &t,
        &gaitlab::pipeline::Settings::for_trial(&t),
    )
    .unwrap();
    let e = r.emg.as_ref().expect("EMG analysed");
    let names: Vec<&str> = e.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["R_RF", "R_ST", "R_TA", "R_GL", "R_PE"]);
    assert_eq!(e.other_side, ["L_RF", "L_ST", "L_TA", "L_GL", "L_PE"]);
    assert!(e.unmapped.iter().any(|n| n == "Pin 1"));
    assert_eq!(e.agreement[0].agreement.len(), 5);
}

/// The activations figure (TUI and SVG alike) overlays the EMG envelope of a mapped muscle.
#[test]
fn the_activation_figure_overlays_the_emg_envelope() {
    let Some(t) = rajagopal() else { return };
    let r = gaitlab::pipeline::run_in(
        &gaitlab::context::Context::silent(),
        &t,
        &gaitlab::pipeline::Settings::for_trial(&t),
    )
    .unwrap();
    let keys = gaitlab::plot::muscle_keys(&r);
    let soleus = keys.iter().position(|k| k == "soleus").unwrap();
    let fig = gaitlab::plot::activations(&r, &[soleus]);
    let labels: Vec<&str> = fig.panels[0].series.iter().map(|s| s.label.as_str()).collect();
    assert!(labels.contains(&"EMG SOL (÷ peak)"), "{labels:?}");
    let svg = gaitlab::export::svg::render(&fig).unwrap();
    assert!(svg.contains("EMG SOL"), "the SVG legend names the EMG");
}
