//! The independent-segment (Plug-in Gait) model against the multibody kinematics on the
//! Vicon full-body capture: the segments' frames, angles and Newton–Euler from the same
//! protocol measurement, and the multibody model's consistent kinematics alone.

use criterion::{Criterion, criterion_group, criterion_main};
use gaitlab::context::Context;
use gaitlab::kinematics;
use gaitlab::model::ModelTables;
use gaitlab::pipeline::Settings;
use gaitlab::protocol::{Protocol, measurement};
use gaitlab::signal;
use gaitlab::trial::TrialSource;
use std::hint::black_box;
use std::path::PathBuf;

fn segments_against_multibody(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/trials/c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    if !path.exists() {
        eprintln!("skipped segments: {} absent", path.display());
        return;
    }
    let trial = gaitlab::session::open(&TrialSource::resolve(&path).unwrap(), &Default::default(), None, true).unwrap();
    let s = Settings::for_trial(&trial).unwrap();
    let ctx = Context::silent();
    let tables = ModelTables::process().unwrap();
    let proto = Protocol::load(trial.protocol.as_ref().unwrap(), &tables).unwrap();
    let feet = measurement::foot_markers(&trial, Some(&proto));
    let prepared = signal::stage(&ctx, &trial, &s.signal, &s.cycle, feet).unwrap();
    let (frames, cycle) = prepared.cycle_frames().unwrap();
    let mo = measurement::stage(&ctx, &trial, &prepared, &proto, &tables, &s.signal, &frames).unwrap();
    let mut group = c.benchmark_group(format!("full-body Plug-in Gait capture ({} frames)", frames.len()));
    group.bench_function("segments: frames, angles, Newton–Euler", |b| {
        b.iter(|| {
            let inputs = gaitlab::segments::SegmentInputs {
                protocol: &proto,
                tables: &tables,
                measured: &mo.measured,
                markers: gaitlab::settings::SegmentMarkers::Filtered,
                subject: &mo.subject,
                frames: &frames,
                cycle,
                prepared: &prepared,
                feet: &prepared.feet,
                mass_kg: trial.subject.mass_kg,
                kinetics: true,
                cycles: &prepared.cycles,
                vendor_points: &trial.markers.virtual_points,
                constants: Default::default(),
            };
            black_box(gaitlab::segments::stage(&ctx, Default::default(), &inputs).unwrap())
        })
    });
    group.bench_function("multibody: consistent kinematics", |b| {
        b.iter(|| {
            let window = kinematics::Window {
                frames: frames.clone(),
                rate_hz: prepared.rate_hz,
                cycle,
            };
            black_box(
                kinematics::stage(
                    &ctx,
                    tables.clone(),
                    &proto,
                    &mo,
                    &trial.subject,
                    &window,
                    &s.kinematics,
                )
                .unwrap(),
            )
        })
    });
    group.finish();
}

criterion_group!(benches, segments_against_multibody);
criterion_main!(benches);
