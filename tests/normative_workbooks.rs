//! The normative datasets as they are distributed: the Schwartz 2008 workbooks (.xlsx and the
//! original .xls, wide layout) read into the same bands as the long CSV converted from them
//! independently (../shared/reference/normative/SOURCE.md), and the Pinzone 2014 kinetic names.

use gaitlab::cycles::TableKind;
use gaitlab::normative::{Normative, load};
use std::path::PathBuf;

fn normative_dir() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/normative");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: {} is absent", p.display());
        None
    }
}

fn same_bands(a: &Normative, b: &Normative, what: &str) -> usize {
    let mut compared = 0;
    for band in &a.bands {
        let Some(other) = b.band(band.table, &band.variable) else {
            panic!("{what}: {:?}/{} missing", band.table, band.variable);
        };
        assert_eq!(band.pct.len(), other.pct.len(), "{what}: {}", band.variable);
        for k in 0..band.pct.len() {
            assert!((band.pct[k] - other.pct[k]).abs() < 1e-9);
            // The CSV holds 6 significant digits; the .xlsx gives mean − SD from 4 decimals.
            for (x, y) in [
                (band.mean[k], other.mean[k]),
                (band.lower[k], other.lower[k]),
                (band.upper[k], other.upper[k]),
            ] {
                assert!(
                    (x - y).abs() <= 2e-4 * y.abs().max(1.0),
                    "{what}: {} at {} %: {x} vs {y}",
                    band.variable,
                    band.pct[k]
                );
            }
        }
        compared += 1;
    }
    compared
}

#[test]
fn the_schwartz_workbooks_give_the_bands_of_the_long_csv() {
    let Some(dir) = normative_dir() else { return };
    let csv = load(&dir.join("schwartz2008_curves.csv"), Some("Free")).unwrap();
    for (file, expect_knee_frontal) in [
        ("Formatted- Schwartz2008.xlsx", true),
        ("Original- Schwartz2008.xls", false),
    ] {
        let book = load(&dir.join(file), None).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(
            book.group.as_deref().map(|g| g.replace(' ', "")),
            Some("Free".into()),
            "{file}"
        );
        let n = same_bands(&book, &csv, file);
        // 9 angles incl. foot progression, 4 or 5 moments, 3 powers.
        assert!(n >= 16, "{file}: {n} bands");
        assert!(
            book.band(TableKind::JointAngles, "foot_progression").is_some(),
            "{file}"
        );
        assert!(book.band(TableKind::JointPowers, "ankle_power").is_some(), "{file}");
        // The original sheet labels its knee ab/adduction block "Knee Ext/Flexion" a second
        // time: that block is skipped and said so, never merged into the knee flexion moments.
        assert_eq!(
            book.band(TableKind::JointMoments, "knee_frontal").is_some(),
            expect_knee_frontal,
            "{file}"
        );
        if !expect_knee_frontal {
            assert!(
                book.notes
                    .iter()
                    .any(|s| s.contains("second block named 'Knee Ext/Flexion'")),
                "{:?}",
                book.notes
            );
        }
        assert!(book.notes.iter().any(|s| s.contains("sheet 'EMG'")), "{:?}", book.notes);
        // The cycle events of the same group, fractions read as %.
        let stance = book
            .parameter("stance_pct")
            .unwrap_or_else(|| panic!("{file}: {:?}", book.parameters));
        assert!(
            (stance.mean - 59.0).abs() < 1e-9 && (stance.sd - 2.0).abs() < 1e-9,
            "{stance:?}"
        );
        let slow = load(&dir.join(file), Some("very slow")).unwrap();
        assert!((slow.parameter("stance_pct").unwrap().mean - 68.0).abs() < 1e-9);
        assert!(slow.group.unwrap().replace(' ', "").eq_ignore_ascii_case("VerySlow"));
    }
}

#[test]
fn pinzone_kinetic_names_and_a_wide_csv_are_read_and_a_bad_file_says_what_was_expected() {
    let Some(dir) = normative_dir() else { return };
    let p = load(&dir.join("pinzone2014_curves.csv"), None).unwrap();
    for (t, v) in [
        (TableKind::JointMoments, "hip_sagittal"),
        (TableKind::JointMoments, "ankle_sagittal"),
        (TableKind::JointMoments, "knee_frontal"),
        (TableKind::JointPowers, "ankle_power"),
        (TableKind::JointAngles, "foot_progression"),
    ] {
        assert!(p.band(t, v).is_some(), "Pinzone {v}; notes {:?}", p.notes);
    }
    // Plantarflexor moment peak about 1.2 N·m/kg (SOURCE.md).
    let pf = p.band(TableKind::JointMoments, "ankle_sagittal").unwrap();
    let peak = pf.mean.iter().cloned().fold(f64::MIN, f64::max);
    assert!((1.0..1.4).contains(&peak), "{peak}");
    let tmp = std::env::temp_dir().join(format!("gaitlab-normative-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    // A sheet saved as CSV: the wide layout.
    let wide =
        "Angle,% Gait Cycle,Free,,\n,,-1sd,mean,+1sd\nKnee Flex/Extension,0,1,5,9\nKnee Flex/Extension,1,2,6,10\n";
    std::fs::write(tmp.join("wide.csv"), wide).unwrap();
    let w = load(&tmp.join("wide.csv"), None).unwrap();
    let k = w.band(TableKind::JointAngles, "knee_flexion").unwrap();
    assert_eq!((k.pct.clone(), k.lower.clone()), (vec![0.0, 100.0], vec![1.0, 2.0]));
    std::fs::write(tmp.join("bad.csv"), "name,value\nknee,1\n").unwrap();
    let e = load(&tmp.join("bad.csv"), None).unwrap_err().to_string();
    assert!(
        e.contains("expected the long layout") && e.contains("wide layout"),
        "{e}"
    );
    std::fs::write(tmp.join("bin.csv"), [0xffu8, 0xfe, 0x00, 0x41]).unwrap();
    let e = load(&tmp.join("bin.csv"), None).unwrap_err().to_string();
    assert!(e.contains("nor a .xlsx/.xls/.ods workbook"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A minimal .xlsx with the given sheet XML (cells in `sheetData`).
fn xlsx(path: &std::path::Path, sheet_data: &str) {
    use std::io::Write;
    let f = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(f);
    let o = zip::write::SimpleFileOptions::default();
    let files = [
        (
            "[Content_Types].xml",
            r#"<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types"><Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/><Default Extension="xml" ContentType="application/xml"/><Override PartName="/xl/workbook.xml" ContentType="application/vnd.openxmlformats-officedocument.spreadsheetml.sheet.main+xml"/><Override PartName="/xl/worksheets/sheet1.xml" ContentType="application/vnd.openxmlformats-officedocument.spreadsheetml.worksheet+xml"/></Types>"#.to_string(),
        ),
        (
            "_rels/.rels",
            r#"<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships"><Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/2006/relationships/officeDocument" Target="xl/workbook.xml"/></Relationships>"#.to_string(),
        ),
        (
            "xl/workbook.xml",
            r#"<?xml version="1.0" encoding="UTF-8"?><workbook xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main" xmlns:r="http://schemas.openxmlformats.org/officeDocument/2006/relationships"><sheets><sheet name="Joint Rotations" sheetId="1" r:id="rId1"/></sheets></workbook>"#.to_string(),
        ),
        (
            "xl/_rels/workbook.xml.rels",
            r#"<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships"><Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/2006/relationships/worksheet" Target="worksheets/sheet1.xml"/></Relationships>"#.to_string(),
        ),
        (
            "xl/worksheets/sheet1.xml",
            format!(r#"<?xml version="1.0" encoding="UTF-8"?><worksheet xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main"><sheetData>{sheet_data}</sheetData></worksheet>"#),
        ),
    ];
    for (name, text) in files {
        z.start_file(name, o).unwrap();
        z.write_all(text.as_bytes()).unwrap();
    }
    z.finish().unwrap();
}

#[test]
fn a_workbook_written_here_is_read_and_one_with_a_far_off_cell_is_refused() {
    let tmp = std::env::temp_dir().join(format!("gaitlab-xlsx-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let s = |r: usize, c: &str, v: &str| format!(r#"<c r="{c}{r}" t="inlineStr"><is><t>{v}</t></is></c>"#);
    let n = |r: usize, c: &str, v: f64| format!(r#"<c r="{c}{r}"><v>{v}</v></c>"#);
    let rows = [
        format!(
            "<row r=\"1\">{}{}{}</row>",
            s(1, "A", "Angle"),
            s(1, "B", "% Gait Cycle"),
            s(1, "C", "Free")
        ),
        format!(
            "<row r=\"2\">{}{}{}</row>",
            s(2, "C", "-1sd"),
            s(2, "D", "mean"),
            s(2, "E", "+1sd")
        ),
        format!(
            "<row r=\"3\">{}{}{}{}{}</row>",
            s(3, "A", "Knee Flex/Extension"),
            n(3, "B", 0.0),
            n(3, "C", 1.0),
            n(3, "D", 5.0),
            n(3, "E", 9.0)
        ),
        format!(
            "<row r=\"4\">{}{}{}{}{}</row>",
            s(4, "A", "Knee Flex/Extension"),
            n(4, "B", 1.0),
            n(4, "C", 2.0),
            n(4, "D", 6.0),
            n(4, "E", 10.0)
        ),
    ];
    let good = tmp.join("good.xlsx");
    xlsx(&good, &rows.concat());
    let w = load(&good, None).unwrap();
    let k = w.band(TableKind::JointAngles, "knee_flexion").unwrap();
    assert_eq!((k.pct.clone(), k.upper.clone()), (vec![0.0, 100.0], vec![9.0, 10.0]));
    // One cell at the sheet's last row and column: a dense range would be 17 billion cells.
    let bomb = tmp.join("bomb.xlsx");
    xlsx(
        &bomb,
        &format!("{}<row r=\"1048576\">{}</row>", rows.concat(), n(1048576, "XFD", 1.0)),
    );
    let e = load(&bomb, None).unwrap_err().to_string();
    assert!(e.contains("beyond the 100000 rows"), "{e}");
    // A zip that is no workbook.
    let junk = tmp.join("junk.xlsx");
    {
        use std::io::Write;
        let mut z = zip::ZipWriter::new(std::fs::File::create(&junk).unwrap());
        z.start_file("a.txt", zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(b"hello").unwrap();
        z.finish().unwrap();
    }
    let e = load(&junk, None).unwrap_err().to_string();
    assert!(e.contains("not a readable .xlsx/.xls/.ods workbook"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}
