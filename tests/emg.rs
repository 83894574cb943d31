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
