#![allow(clippy::needless_range_loop)]
//! Force platforms of TYPE 1, 2, 3 and 4 written into a synthetic C3D with a known ground
//! reaction (force, COP, free moment) are read back to that reaction, in the ISB frame.

use gaitlab::math::Vec3;
use gaitlab::signal::events::{cop, free_moment};
use gaitlab::trial::c3d::{C3dWriteSpec, Param, ParamData, write_minimal};
use gaitlab::trial::{TrialSource, load_trial};

/// Ground reaction on the subject in the C3D lab (Z up, walking +X): force, COP (mm), free moment.
fn reaction(k: usize) -> (Vec3, Vec3, f64) {
    let s = k as f64 * 0.01;
    let f = Vec3::new(60.0 + 20.0 * s.sin(), -25.0 + 5.0 * s, 650.0 + 80.0 * (2.0 * s).cos());
    let c = Vec3::new(310.0 + 40.0 * s, 180.0 - 15.0 * s, 0.0);
    (f, c, 3.0 + 2.0 * s.cos())
}

/// Plate geometry: centre (300, 200, 0) mm, 400 × 600 mm; plate axes X = lab x, Y = −lab y, Z down.
fn corners() -> Vec<f32> {
    let (cx, cy, a, b) = (300.0f32, 200.0f32, 200.0f32, 300.0f32);
    vec![
        cx + a,
        cy - b,
        0.0,
        cx - a,
        cy - b,
        0.0,
        cx - a,
        cy + b,
        0.0,
        cx + a,
        cy + b,
        0.0,
    ]
}

fn plate_frame(v: Vec3) -> Vec3 {
    Vec3::new(v.x, -v.y, -v.z)
}

fn channels(ty: u8, k: usize, origin: Vec3, cal_inv: &[[f64; 6]; 6]) -> Vec<f32> {
    let (f_sub, cop_lab, t) = reaction(k);
    let centre = Vec3::new(300.0, 200.0, 0.0);
    // Load on the plate = − reaction; plate-frame components; lengths in mm, moments N·mm.
    let fp = plate_frame(-f_sub);
    let cp = plate_frame(cop_lab - centre);
    let tp = plate_frame(Vec3::new(0.0, 0.0, -t * 1000.0));
    let m_surf = cp.cross(&fp) + tp;
    match ty {
        1 => vec![fp.x, fp.y, fp.z, cp.x, cp.y, tp.z]
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        3 => {
            let (a, b, az0) = (origin.x, origin.y, origin.z);
            let ms = m_surf - fp.cross(&Vec3::new(0.0, 0.0, az0));
            let (u, v, s) = (ms.x / b, ms.y / a, fp.z);
            let fz = [
                (s + u - v) / 4.0,
                (s + u + v) / 4.0,
                (s - u + v) / 4.0,
                (s - u - v) / 4.0,
            ];
            let fx34 = (fp.x + ms.z / b) / 2.0;
            let fx12 = fp.x - fx34;
            vec![fx12, fx34, fp.y / 2.0, fp.y / 2.0, fz[0], fz[1], fz[2], fz[3]]
                .into_iter()
                .map(|v| v as f32)
                .collect()
        }
        _ => {
            let mo = m_surf - fp.cross(&origin);
            let w = [fp.x, fp.y, fp.z, mo.x, mo.y, mo.z];
            let w = if ty == 4 {
                std::array::from_fn::<f64, 6, _>(|r| (0..6).map(|c| cal_inv[r][c] * w[c]).sum())
            } else {
                w
            };
            w.iter().map(|&v| v as f32).collect()
        }
    }
}

#[test]
fn every_plate_type_reads_back_the_known_reaction() {
    // A calibration matrix and its inverse: CAL = D (I + E), small off-diagonals E.
    let d = [1.5, 1.4, 6.0, 740.0, 745.0, 370.0];
    let mut cal = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            cal[r][c] = d[r]
                * (if r == c {
                    1.0
                } else {
                    0.01 * ((r * 7 + c * 3) % 5) as f64 - 0.02
                });
        }
    }
    let cal_m = nalgebra::Matrix6::from_fn(|r, c| cal[r][c]);
    let inv = cal_m.try_inverse().unwrap();
    let cal_inv: [[f64; 6]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| inv[(r, c)]));
    for ty in [1u8, 2, 3, 4] {
        let origin = match ty {
            3 => Vec3::new(120.0, 200.0, -45.0),
            1 => Vec3::zeros(),
            _ => Vec3::new(0.8, -0.6, -38.0),
        };
        let frames = 60;
        let per = 10;
        let nch = if ty == 3 { 8 } else { 6 };
        let mut analog = vec![Vec::new(); nch];
        for k in 0..frames * per {
            for (c, v) in channels(ty, k, origin, &cal_inv).into_iter().enumerate() {
                analog[c].push(v);
            }
        }
        // Pelvis and foot markers moving forward at 1 m/s, 1 m up (mm).
        let names = ["RASI", "LASI", "RPSI", "LPSI", "RHEE", "RTOE", "LHEE", "LTOE"];
        let offs = [
            (100.0, 120.0, 1000.0),
            (100.0, 280.0, 1000.0),
            (-50.0, 160.0, 1050.0),
            (-50.0, 240.0, 1050.0),
            (250.0, 180.0, 40.0),
            (420.0, 180.0, 40.0),
            (-350.0, 380.0, 40.0),
            (-180.0, 380.0, 40.0),
        ];
        let points: Vec<Vec<[f32; 3]>> = offs
            .iter()
            .map(|o| {
                (0..frames)
                    .map(|f| [(o.0 + 10.0 * f as f64) as f32, o.1 as f32, o.2 as f32])
                    .collect()
            })
            .collect();
        let mut extra = vec![
            (
                "FORCE_PLATFORM".to_string(),
                "USED".to_string(),
                Param {
                    dims: vec![],
                    data: ParamData::Int(vec![1]),
                },
            ),
            (
                "FORCE_PLATFORM".into(),
                "TYPE".into(),
                Param {
                    dims: vec![1],
                    data: ParamData::Int(vec![ty as i16]),
                },
            ),
            (
                "FORCE_PLATFORM".into(),
                "CORNERS".into(),
                Param {
                    dims: vec![3, 4, 1],
                    data: ParamData::Float(corners()),
                },
            ),
            (
                "FORCE_PLATFORM".into(),
                "ORIGIN".into(),
                Param {
                    dims: vec![3, 1],
                    data: ParamData::Float(vec![origin.x as f32, origin.y as f32, origin.z as f32]),
                },
            ),
            (
                "FORCE_PLATFORM".into(),
                "CHANNEL".into(),
                Param {
                    dims: vec![nch, 1],
                    data: ParamData::Int((1..=nch as i16).collect()),
                },
            ),
        ];
        if ty == 4 {
            let mut v = Vec::new();
            for c in 0..6 {
                for r in 0..6 {
                    v.push(cal[r][c] as f32); // first index fastest
                }
            }
            extra.push((
                "FORCE_PLATFORM".into(),
                "CAL_MATRIX".into(),
                Param {
                    dims: vec![6, 6, 1],
                    data: ParamData::Float(v),
                },
            ));
        }
        let units: Vec<String> = match ty {
            1 => ["N", "N", "N", "mm", "mm", "Nmm"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            3 => vec!["N".to_string(); 8],
            _ => ["N", "N", "N", "Nmm", "Nmm", "Nmm"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
        };
        let spec = C3dWriteSpec {
            frame_rate: 100.0,
            first_frame: 1,
            point_labels: names.iter().map(|s| s.to_string()).collect(),
            points,
            analog_per_frame: per,
            analog_labels: (1..=nch).map(|i| format!("CH{i}")).collect(),
            analog_units: units,
            analog: analog.clone(),
            extra,
        };
        let dir = std::env::temp_dir().join(format!("gaitlab-c3d-type{ty}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("plate.c3d");
        std::fs::write(&path, write_minimal(&spec)).unwrap();
        let trial = load_trial(&TrialSource::resolve(&path).unwrap(), &Default::default()).unwrap();
        assert_eq!(trial.lab.up.name(), "+Z");
        assert_eq!(trial.lab.forward.name(), "+X");
        let p = &trial.plates[0];
        assert_eq!(p.plate_type, ty);
        assert_eq!(p.samples(), frames * per);
        for k in [0, 137, 599] {
            let (f_lab, c_lab, t) = reaction(k);
            // ISB = (x, z, −y) for this lab, metres.
            let to_isb = |v: Vec3| Vec3::new(v.x, v.z, -v.y);
            let f = p.force[k];
            let c = cop(&p.origin, &f, &p.moment[k]);
            let tz = free_moment(&f, &p.moment[k]);
            let ef = (f - to_isb(f_lab)).norm() / f_lab.norm();
            let ec = (c - to_isb(c_lab) * 1e-3).norm();
            assert!(ef < 1e-5, "TYPE {ty} sample {k}: force {f:?} vs {:?}", to_isb(f_lab));
            assert!(ec < 1e-5, "TYPE {ty} sample {k}: COP off by {ec} m");
            assert!((tz - t).abs() < 1e-3, "TYPE {ty} sample {k}: free moment {tz} vs {t}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
