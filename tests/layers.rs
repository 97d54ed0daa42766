//! The layers point one way: a module may use only modules of a lower layer (and the crate
//! root's `Error`, `Result`, `shared_data_dir`). This reads every `crate::` path in `src/`
//! (test modules included: fixtures live low enough for every layer to use them) and fails
//! naming each path that runs up or sideways. The table is ARCHITECTURE.md's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Layer of each top-level module; a module may use only modules of a strictly lower layer.
const LAYERS: &[(&str, u32)] = &[
    ("error", 0),
    ("geom", 1),
    ("structure", 2),
    ("io", 3),
    ("render", 4),
    ("plot", 5),
    ("model", 6),
    ("train", 7),
    ("transfer", 7),
    ("compose", 8),
    ("jobs", 9),
    ("bench", 10),
    ("apps", 10),
    ("server", 11),
    ("cli", 12),
];

/// Items of the crate root every layer may use.
const ROOT_ITEMS: &[&str] = &[
    "Error",
    "Result",
    "shared_data_dir",
    "shared_data_for_test",
    "SKIP_DATA_TESTS",
    "self",
];

fn layer_of(module: &str) -> Option<u32> {
    LAYERS.iter().find(|(m, _)| *m == module).map(|(_, l)| *l)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The first identifier at the start of `s` (after spaces).
fn ident(s: &str) -> &str {
    let s = s.trim_start();
    let end = s
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    &s[..end]
}

/// Top-level modules named by the `crate::` paths of one line of code (comments removed).
fn used_modules(code: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        // `$crate::` in macros and `scores::crate` never occur; skip `foo_crate::`.
        let before = rest[..at].chars().last();
        let after = &rest[at + "crate::".len()..];
        rest = after;
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
            continue;
        }
        if let Some(group) = after.strip_prefix('{') {
            // `crate::{a::x, b, c::{..}}`: the first identifier of each top-level item.
            let mut depth = 0;
            let mut item_start = true;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if item_start && !c.is_whitespace() => {
                        item_start = false;
                        found.push(ident(&group[i..]).to_string());
                    }
                    _ => {}
                }
            }
        } else {
            found.push(ident(after).to_string());
        }
    }
    found
}

/// Code of a file with `//` comments (doc comments included) removed, joined into one string
/// so that `use crate::{` groups spanning lines are read whole.
fn code_without_comments(text: &str) -> String {
    text.lines()
        .map(|line| match line.find("//") {
            Some(at) if !line[..at].contains('"') => &line[..at],
            _ => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn no_module_uses_a_module_above_or_beside_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    assert!(
        files.len() > 50,
        "found only {} source files under {}",
        files.len(),
        src.display()
    );
    let mut violations: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        let top = rel.components().next().unwrap().as_os_str().to_string_lossy();
        let module = top.trim_end_matches(".rs");
        if matches!(module, "lib" | "main") {
            continue; // the crate root declares the modules and the binary runs the CLI
        }
        let own = layer_of(module).unwrap_or_else(|| {
            panic!("src/{top} is not in the layer table of tests/layers.rs and ARCHITECTURE.md")
        });
        let text = std::fs::read_to_string(file).unwrap();
        for used in used_modules(&code_without_comments(&text)) {
            if used == module || ROOT_ITEMS.contains(&used.as_str()) {
                continue;
            }
            match layer_of(&used) {
                Some(l) if l < own => {}
                Some(_) => violations
                    .entry(format!("src/{} ({module})", rel.display()))
                    .or_default()
                    .push(used),
                None => violations
                    .entry(format!("src/{} ({module})", rel.display()))
                    .or_default()
                    .push(format!("{used} (not a module in the table)")),
            }
        }
    }
    let report: Vec<String> = violations
        .iter()
        .map(|(file, used)| {
            let mut used = used.clone();
            used.sort();
            used.dedup();
            format!("{file} uses {}", used.join(", "))
        })
        .collect();
    assert!(
        report.is_empty(),
        "imports that run up or across a layer:\n{}",
        report.join("\n")
    );
}

#[test]
fn the_reader_finds_grouped_and_plain_paths() {
    let code = "use crate::{geom::Obb, io::{a, b}, Result};\nlet x = crate::bench::f();";
    assert_eq!(used_modules(code), ["geom", "io", "Result", "bench"]);
    assert_eq!(used_modules("my_crate::x; $crate::y"), Vec::<String>::new());
    assert_eq!(
        code_without_comments("a // crate::bench\n/// [`crate::x`]"),
        "a \n"
    );
}
