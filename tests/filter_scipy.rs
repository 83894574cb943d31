//! The Butterworth filter agrees with scipy.signal (butter + filtfilt, same odd padding)
//! on fixtures made by tests/fixtures/filter/make_fixture.py.

mod common;
#[allow(unused_imports)]
use common::ZipEq;
use gaitlab::signal::butterworth::{CutoffConvention, design, filtfilt};
use std::path::Path;

fn read_case(name: &str) -> (String, Vec<f64>, Vec<f64>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/filter")
        .join(format!("{name}.csv"));
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    lines.next();
    let (mut x, mut y) = (vec![], vec![]);
    for l in lines {
        let (a, b) = l.split_once(',').unwrap();
        x.push(a.parse().unwrap());
        y.push(b.parse().unwrap());
    }
    (header, x, y)
}

fn field(header: &str, key: &str) -> String {
    header
        .split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .unwrap()
        .to_string()
}

#[test]
fn filtfilt_matches_scipy_to_1e9() {
    for case in [
        "markers_100hz_4hz_pad9",
        "markers_100hz_4hz_pad100",
        "forces_1000hz_10hz_pad1000",
        "markers_60hz_6hz_winter_pad60",
        "short_100hz_4hz_pad9",
    ] {
        let (h, x, expected) = read_case(case);
        let fs: f64 = field(&h, "fs").parse().unwrap();
        let fc: f64 = field(&h, "fc").parse().unwrap();
        let pad: usize = field(&h, "padlen").parse().unwrap();
        let conv = if field(&h, "convention") == "winter" {
            CutoffConvention::Winter
        } else {
            CutoffConvention::Matlab
        };
        let f = design(fc, fs, conv).unwrap();
        let y = filtfilt(&f, &x, pad).unwrap();
        let err = y
            .iter()
            .zip_eq(&expected)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "{case}: max |gaitlab − scipy| = {err:e}");
    }
}
