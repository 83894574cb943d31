//! The import rule of ARCHITECTURE.md: the crate's top-level modules form a chain without
//! cycles — no module uses, directly or through others, a module that uses it. Read from
//! the sources (`crate::<module>` and `use crate::{…}` references), so a new cycle fails here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Top-level module of a source file: src/a.rs and src/a/… are module `a`.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_string_lossy().to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib" && name != "main").then_some(name)
}

fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let modules: BTreeSet<String> = files.iter().filter_map(|f| module_of(&src, f)).collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = modules.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
    for f in &files {
        let Some(from) = module_of(&src, f) else { continue };
        let text = std::fs::read_to_string(f).unwrap();
        // Drop comments so that doc links and prose do not count.
        let code: String = text
            .lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .collect::<Vec<_>>()
            .join("\n");
        let mut rest = code.as_str();
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + 7..];
            let names: Vec<String> = if let Some(inner) = rest.strip_prefix('{') {
                let end = inner.find('}').unwrap_or(inner.len());
                inner[..end]
                    .split(',')
                    .map(|s| s.trim().split("::").next().unwrap_or("").to_string())
                    .collect()
            } else {
                vec![rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()]
            };
            for n in names {
                if n != from && modules.contains(&n) {
                    g.get_mut(&from).unwrap().insert(n);
                }
            }
        }
    }
    g
}

#[test]
fn top_level_modules_import_without_cycles() {
    let g = graph();
    // Kahn's algorithm: what cannot be ordered lies on a cycle.
    let mut indegree: BTreeMap<&String, usize> = g.keys().map(|k| (k, 0)).collect();
    for deps in g.values() {
        for d in deps {
            *indegree.get_mut(d).unwrap() += 1;
        }
    }
    let mut ready: Vec<&String> = indegree.iter().filter(|(_, n)| **n == 0).map(|(k, _)| *k).collect();
    let mut order = Vec::new();
    while let Some(m) = ready.pop() {
        order.push(m.clone());
        for d in &g[m] {
            let n = indegree.get_mut(d).unwrap();
            *n -= 1;
            if *n == 0 {
                ready.push(d);
            }
        }
    }
    let stuck: Vec<String> = g
        .iter()
        .filter(|(k, _)| !order.contains(k))
        .map(|(k, v)| format!("{k} -> {v:?}"))
        .collect();
    assert!(stuck.is_empty(), "import cycle among: {stuck:#?}");
    // The chain of the pipeline holds: each stage may use those before it, never after.
    let chain = [
        "trial",
        "signal",
        "multibody",
        "model",
        "protocol",
        "kinematics",
        "dynamics",
        "segments",
        "muscle",
        "optim",
        "pipeline",
    ];
    for (i, a) in chain.iter().enumerate() {
        for b in &chain[i + 1..] {
            assert!(
                !g[*a].contains(*b),
                "{a} imports {b}, which comes after it in the pipeline"
            );
        }
    }
    for shell in ["tui", "cli"] {
        for m in chain {
            assert!(!g[m].contains(shell), "{m} imports the shell {shell}");
        }
    }
}

/// The settings module is the bottom layer: it imports only the error type and the cut-off
/// parser, so every stage can take its settings from it.
#[test]
fn settings_import_nothing_above_them() {
    let g = graph();
    let allowed: BTreeSet<String> = ["error", "cutoff"].iter().map(|s| s.to_string()).collect();
    let extra: Vec<&String> = g["settings"].difference(&allowed).collect();
    assert!(extra.is_empty(), "settings imports {extra:?}");
}

/// Lines of every function of `src/` (from its `fn` line to its closing brace; braces inside
/// strings, characters and comments not counted).
fn function_lengths() -> Vec<(usize, String)> {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            let t = t
                .strip_prefix("pub(crate) ")
                .or_else(|| t.strip_prefix("pub "))
                .unwrap_or(t);
            let Some(rest) = t.strip_prefix("fn ") else { continue };
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            let (mut depth, mut started) = (0i64, false);
            for (j, l) in lines.iter().enumerate().skip(i) {
                let code = strip_literals(l);
                if !started && code.contains(';') && !code.contains('{') {
                    break;
                }
                for c in code.chars() {
                    match c {
                        '{' => {
                            depth += 1;
                            started = true;
                        }
                        '}' => depth -= 1,
                        _ => {}
                    }
                }
                if started && depth == 0 {
                    out.push((j - i + 1, format!("{}:{} {name}", f.display(), i + 1)));
                    break;
                }
            }
        }
    }
    out
}

/// A line without its string and character literals and its comment.
fn strip_literals(line: &str) -> String {
    let mut out = String::new();
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' => {
                while let Some(d) = chars.next() {
                    if d == '\\' {
                        chars.next();
                    } else if d == '"' {
                        break;
                    }
                }
            }
            '\'' => {
                // A char literal ('x', '\n'), not a lifetime.
                let rest: String = chars.clone().take(3).collect();
                if rest.starts_with('\\') || rest.chars().nth(1) == Some('\'') {
                    for d in chars.by_ref() {
                        if d == '\'' {
                            break;
                        }
                    }
                }
            }
            '/' if chars.peek() == Some(&'/') => break,
            _ => out.push(c),
        }
    }
    out
}

/// One function per report section, plate type, landmark kind…: none grows past 150 lines.
#[test]
fn no_function_is_longer_than_150_lines() {
    let long: Vec<(usize, String)> = function_lengths().into_iter().filter(|(n, _)| *n > 150).collect();
    assert!(long.is_empty(), "functions over 150 lines: {long:#?}");
    // The counter sees functions at all.
    assert!(function_lengths().len() > 500);
}
