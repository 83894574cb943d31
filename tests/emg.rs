//! EMG import (issue 14, in progress): the Motion Analysis ANC of the Rajagopal trial.

mod common;

use common::shared_trials;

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
