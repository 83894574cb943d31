//! Robustness of the readers (issue 13): deterministic byte- and line-level mutations of
//! every shared trial file (C3D, TRC, MOT) and of generated gaitlab CSV and manifests. Every
//! case must end in a clean error or a result — never a panic or a hang. Counts are printed
//! (`cargo test --release --test fuzz_readers -- --nocapture`). Crafted C3D headers (frame
//! counts, point and channel counts, pointers beyond the file) are in tests/hostile.rs: each
//! runs `gaitlab check` in a child under an address-space limit, so memory is bounded too.

mod common;

use common::shared_trials;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

#[derive(Default, Debug)]
struct Tally {
    cases: usize,
    errors: usize,
    results: usize,
    panics: Vec<String>,
    hangs: Vec<String>,
}

/// Run `f` on its own thread with a time limit; a panic or a timeout is recorded.
fn run_case(tally: &mut Tally, what: String, f: impl FnOnce() -> bool + Send + 'static) {
    tally.cases += 1;
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::spawn(move || {
        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
        let _ = tx.send(ok);
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(Ok(true)) => tally.results += 1,
        Ok(Ok(false)) => tally.errors += 1,
        Ok(Err(_)) => tally.panics.push(what),
        Err(_) => {
            tally.hangs.push(what);
            return; // leave the thread; the test fails below
        }
    }
    let _ = handle.join();
}

/// Byte-level mutations of a binary file.
fn mutate_bytes(rng: &mut Rng, orig: &[u8]) -> (String, Vec<u8>) {
    let mut b = orig.to_vec();
    // Most structure is in the first blocks (header, parameters): aim there half the time.
    let span = |rng: &mut Rng, b: &[u8]| {
        if rng.below(2) == 0 {
            rng.below(b.len().min(16 * 512))
        } else {
            rng.below(b.len())
        }
    };
    match rng.below(6) {
        0 => {
            let n = 1 + rng.below(8);
            for _ in 0..n {
                let i = span(rng, &b);
                b[i] ^= 1 << rng.below(8);
            }
            ("bit flips".into(), b)
        }
        1 => {
            let at = rng.below(b.len());
            b.truncate(at);
            (format!("truncated at {at}"), b)
        }
        2 => {
            let i = span(rng, &b);
            let n = (1 + rng.below(512)).min(b.len() - i);
            b[i..i + n].fill(0);
            (format!("zeroed {n} bytes at {i}"), b)
        }
        3 => {
            let i = span(rng, &b) & !3;
            let v: f32 = [f32::NAN, f32::INFINITY, -f32::INFINITY, 3.0e38, -1.0e30][rng.below(5)];
            if i + 4 <= b.len() {
                b[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            (format!("float {v} at {i}"), b)
        }
        4 => {
            // Huge or negative integers where counts live (16-bit words).
            let i = span(rng, &b) & !1;
            let v: u16 = [0xFFFF, 0x7FFF, 0x8000, 0][rng.below(4)];
            if i + 2 <= b.len() {
                b[i..i + 2].copy_from_slice(&v.to_le_bytes());
            }
            (format!("word {v:#x} at {i}"), b)
        }
        _ => {
            let i = span(rng, &b);
            let n = (1 + rng.below(256)).min(b.len() - i);
            let block = b[i..i + n].to_vec();
            b.splice(i..i, block);
            (format!("duplicated {n} bytes at {i}"), b)
        }
    }
}

/// Line-level mutations of a text file.
fn mutate_lines(rng: &mut Rng, orig: &str) -> (String, String) {
    let mut lines: Vec<String> = orig.lines().map(str::to_string).collect();
    if lines.is_empty() {
        return ("empty".into(), String::new());
    }
    // Headers are where parsers branch: aim at the first 12 lines half the time.
    let pick = |rng: &mut Rng, n: usize| {
        if rng.below(2) == 0 {
            rng.below(n.min(12))
        } else {
            rng.below(n)
        }
    };
    let what = match rng.below(8) {
        0 => {
            let i = pick(rng, lines.len());
            lines.remove(i);
            format!("dropped line {}", i + 1)
        }
        1 => {
            let i = pick(rng, lines.len());
            let l = lines[i].clone();
            lines.insert(i, l);
            format!("duplicated line {}", i + 1)
        }
        2 => {
            let i = pick(rng, lines.len());
            let cut = rng.below(lines[i].len() + 1);
            let cut = (0..=cut).rev().find(|c| lines[i].is_char_boundary(*c)).unwrap_or(0);
            lines[i].truncate(cut);
            format!("line {} cut at {cut}", i + 1)
        }
        3 | 4 => {
            // A number replaced by something else.
            let i = pick(rng, lines.len());
            let tokens: Vec<String> = lines[i].split(['\t', ',', ' ']).map(str::to_string).collect();
            let sep = if lines[i].contains('\t') {
                "\t"
            } else if lines[i].contains(',') {
                ","
            } else {
                " "
            };
            let j = rng.below(tokens.len());
            let repl = [
                "NaN",
                "inf",
                "-inf",
                "1e308",
                "-1e308",
                "abc",
                "",
                "99999999999",
                "-1",
                "0",
            ][rng.below(10)];
            let mut t = tokens;
            t[j] = repl.to_string();
            lines[i] = t.join(sep);
            format!("line {} field {} = '{repl}'", i + 1, j + 1)
        }
        5 => {
            let i = pick(rng, lines.len());
            lines[i].push_str("\t1.0\t2.0");
            format!("line {} two extra columns", i + 1)
        }
        6 => {
            let at = rng.below(lines.len());
            lines.truncate(at);
            format!("truncated to {at} lines")
        }
        _ => {
            let i = rng.below(lines.len());
            lines.insert(i, "\u{0}\u{fffd}garbage ☃ \t\t,,,".into());
            format!("garbage line at {}", i + 1)
        }
    };
    (what, lines.join("\n") + "\n")
}

/// Cases per file: `n` in the normal run, ×`GAITLAB_FUZZ_SCALE` when set (a longer hunt).
fn cases(n: usize) -> usize {
    n * std::env::var("GAITLAB_FUZZ_SCALE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
}

fn tmp_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitlab-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn mutated_inputs_end_in_a_clean_error_or_a_result() {
    let Some(shared) = shared_trials() else { return };
    let mut tally = Tally::default();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let dir = tmp_dir();
    let c3ds: Vec<PathBuf> = [
        "c3d-vicon-pig-3fp/Vicon_analysis.c3d",
        "c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d",
        "c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d",
        "c3d-mac-walk1/Walk1.c3d",
        "c3d-opensim-walking2/walking2.c3d",
    ]
    .iter()
    .map(|p| shared.join(p))
    .collect();
    for path in &c3ds {
        let orig = std::fs::read(path).unwrap();
        for _ in 0..cases(40) {
            let (what, bytes) = mutate_bytes(&mut rng, &orig);
            let p = path.clone();
            run_case(
                &mut tally,
                format!("{}: {what}", path.display()),
                move || match gaitlab::trial::c3d::parse(&p, &bytes) {
                    Ok(f) => gaitlab::trial::c3d::interpret(&f).is_ok(),
                    Err(_) => false,
                },
            );
        }
    }
    let texts: Vec<PathBuf> = [
        "opensim-subject01/subject01_walk1.trc",
        "opensim-subject01/subject01_walk1_grf.mot",
        "opensim-rajagopal-walk/motion_capture_walk.trc",
        "opensim-rajagopal-walk/grf_walk.mot",
        "opensim-rajagopal-walk/emg_walk_raw.anc",
    ]
    .iter()
    .map(|p| shared.join(p))
    .collect();
    for path in &texts {
        let orig = std::fs::read_to_string(path).unwrap();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_string();
        for _ in 0..cases(40) {
            let (what, text) = mutate_lines(&mut rng, &orig);
            let (p, ext) = (path.clone(), ext.clone());
            run_case(&mut tally, format!("{}: {what}", path.display()), move || {
                if ext == "trc" {
                    gaitlab::trial::trc::parse(&p, &text).is_ok()
                } else if ext == "anc" {
                    gaitlab::trial::anc::parse(&p, &text).is_ok()
                } else {
                    match gaitlab::trial::mot::parse_table(&p, &text) {
                        Ok(t) => gaitlab::trial::mot::forces_from_table(&p, &t, 20.0, None).is_ok(),
                        Err(_) => false,
                    }
                }
            });
        }
    }
    // gaitlab CSV markers (written from the subject01 TRC) and manifests, through files.
    let trc = gaitlab::trial::trc::read(&shared.join("opensim-subject01/subject01_walk1.trc")).unwrap();
    let mut csv = Vec::new();
    gaitlab::trial::csvfmt::write_markers(&mut csv, trc.rate_hz, &trc.labels, &trc.data).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    let manifest = std::fs::read_to_string(common::fixture("opensim-subject01.toml")).unwrap();
    let fixtures = common::fixture("opensim-subject01.toml")
        .parent()
        .unwrap()
        .to_path_buf();
    for i in 0..cases(60) {
        let (what, text) = mutate_lines(&mut rng, &csv);
        let p = dir.join(format!("m{i}.csv"));
        std::fs::write(&p, &text).unwrap();
        run_case(&mut tally, format!("csv: {what}"), move || {
            gaitlab::trial::csvfmt::read_markers(&p).is_ok()
        });
        let (what, text) = mutate_lines(&mut rng, &manifest);
        // Beside the fixture so its relative paths still lead to the shared files.
        let p = fixtures.join(format!(".fuzz-{}-{i}.toml", std::process::id()));
        std::fs::write(&p, &text).unwrap();
        let q = p.clone();
        run_case(&mut tally, format!("manifest: {what}"), move || {
            let r = gaitlab::trial::TrialSource::resolve(&q)
                .and_then(|s| gaitlab::trial::load_trial(&s, &Default::default()))
                .is_ok();
            let _ = std::fs::remove_file(&q);
            r
        });
        let _ = std::fs::remove_file(&p);
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "fuzz: {} cases, {} clean errors, {} results, {} panics, {} hangs",
        tally.cases,
        tally.errors,
        tally.results,
        tally.panics.len(),
        tally.hangs.len()
    );
    assert!(
        tally.panics.is_empty() && tally.hangs.is_empty(),
        "panics: {:#?}\nhangs: {:#?}",
        tally.panics,
        tally.hangs
    );
    assert!(tally.errors > 0 && tally.results > 0, "both outcomes occur: {tally:?}");
}
