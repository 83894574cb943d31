//! A user's model tables (GAITLAB_DATA) without a joint or segment the code refers to by
//! role fail when the tables load, naming the key — not later, with a panic, in a stage.
//! The tables come from the context's data source: no environment variable is set.

use std::path::PathBuf;

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let q = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

#[test]
fn a_model_table_without_the_right_knee_fails_at_load_naming_it() {
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data");
    let dir = std::env::temp_dir().join(format!("gaitlab-tables-{}", std::process::id()));
    copy_dir(&data, &dir);
    // Rename the joint consistently in every model table (a valid model, but not one
    // with a joint the right leg's muscles, the Newton–Euler check and the plots need).
    for table in ["joints.csv", "segments.csv", "markers.csv"] {
        let p = dir.join("model").join(table);
        let text = std::fs::read_to_string(&p).unwrap();
        std::fs::write(&p, text.replace("r_knee", "right_knee")).unwrap();
    }
    let data = gaitlab::data::Data::new(gaitlab::data::Files::from_dir(&dir));
    let e = gaitlab::model::ModelTables::of(&data).unwrap_err().to_string();
    assert!(e.contains("joints.csv") && e.contains("'r_knee'"), "{e}");
    // Through the pipeline: a run with this context reads these tables and stops there.
    let trial = gaitlab::trial::load_trial(
        &gaitlab::trial::TrialSource::from_arg("demo").unwrap(),
        &Default::default(),
    )
    .unwrap();
    let ctx = gaitlab::context::Context::silent().with_data(&data);
    let s = gaitlab::pipeline::Settings::for_trial(&trial).unwrap();
    let e = gaitlab::pipeline::run_in(&ctx, &trial, &s).unwrap_err().to_string();
    assert!(e.contains("'r_knee'"), "{e}");
    // The process's own data (embedded) is untouched.
    assert!(gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &trial, &s).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}
