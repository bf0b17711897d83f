//! The layer rules of `docs/ARCHITECTURE.md`, checked on the source itself: which layer may
//! name which crate, and that the web layer's files import each other without cycles (a
//! cycle means two resources share code that belongs to neither).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("server")
}

/// Every `.rs` file under `dir`, with its text stripped of comments.
fn sources(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("the source folder reads") {
            let path = entry.expect("an entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let text = std::fs::read_to_string(&path).expect("a source file reads");
                out.push((path, code_of(&text)));
            }
        }
    }
    out.sort();
    out
}

/// The text without `//` comments (doc comments name other modules freely).
fn code_of(text: &str) -> String {
    text.lines()
        .map(|line| match line.find("//") {
            // A "//" inside a string ("https://…") is rare in module code; the lines that
            // have one name no module.
            Some(at) if !line[..at].contains('"') => &line[..at],
            _ => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The sibling modules a file of `http/` names: `super::x`, `super::{x, y::z}` and
/// `crate::http::x`.
fn siblings(code: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    for prefix in ["super::", "crate::http::"] {
        for (at, _) in code.match_indices(prefix) {
            let rest = &code[at + prefix.len()..];
            if let Some(group) = rest.strip_prefix('{') {
                let inner = &group[..group.find('}').unwrap_or(group.len())];
                for part in inner.split(',') {
                    found.insert(ident(part.trim()));
                }
            } else {
                found.insert(ident(rest));
            }
        }
    }
    found.retain(|m| modules.contains(m));
    found
}

fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == node) {
            let mut found = path[at..].to_vec();
            found.push(node.to_owned());
            return Some(found);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_owned());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|node| visit(node, graph, &mut Vec::new(), &mut done))
}

#[test]
fn the_web_layers_files_import_each_other_without_cycles() {
    let http = sources(&root().join("http"));
    let name = |p: &Path| p.file_stem().unwrap().to_string_lossy().into_owned();
    let modules: BTreeSet<String> = http
        .iter()
        .map(|(p, _)| name(p))
        .filter(|m| m != "mod")
        .collect();
    let graph: BTreeMap<String, BTreeSet<String>> = http
        .iter()
        .filter(|(p, _)| name(p) != "mod")
        .map(|(p, code)| {
            let mut deps = siblings(code, &modules);
            deps.remove(&name(p));
            (name(p), deps)
        })
        .collect();
    // The check must see the imports it is about.
    assert!(graph["jobs"].contains("auth"), "{graph:?}");
    assert_eq!(cycle(&graph), None, "http/ imports: {graph:#?}");
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let graph: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(
        cycle(&graph),
        Some(["a", "b", "c", "a"].map(String::from).to_vec())
    );
}

/// Which crates each layer may not name (docs/ARCHITECTURE.md, "Layers").
#[test]
fn no_layer_names_a_crate_it_may_not_use() {
    let rules: [(&str, &[&str]); 13] = [
        ("eyelink", &["axum", "sqlx", "askama"]),
        ("scene", &["axum", "sqlx", "askama"]),
        ("gaze", &["axum", "sqlx", "askama"]),
        ("stats", &["axum", "sqlx", "askama"]),
        ("survey", &["axum", "sqlx", "askama"]),
        ("study", &["axum", "sqlx", "askama"]),
        ("learn", &["axum", "sqlx", "askama"]),
        ("infer", &["axum", "sqlx", "askama"]),
        ("synth", &["axum", "sqlx", "askama"]),
        ("media", &["axum", "sqlx", "askama"]),
        ("app", &["axum", "askama", "crate::http"]),
        ("jobs", &["axum", "askama", "crate::http"]),
        ("store", &["axum", "askama", "crate::http", "crate::app"]),
    ];
    let mut broken = Vec::new();
    for (layer, banned) in rules {
        let dir = root().join(layer);
        assert!(dir.is_dir(), "{layer}/ exists");
        for (path, code) in sources(&dir) {
            for crate_name in banned {
                let named = code.match_indices(crate_name).any(|(at, _)| {
                    let before = code[..at].chars().next_back();
                    let after = code[at + crate_name.len()..].chars().next();
                    !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':')
                        && after == Some(':')
                });
                if named {
                    broken.push(format!("{} names {crate_name}", path.display()));
                }
            }
        }
    }
    for file in ["account.rs", "plot.rs", "qr.rs", "sheet.rs"] {
        let code = code_of(&std::fs::read_to_string(root().join(file)).unwrap());
        for crate_name in ["axum::", "sqlx::"] {
            if code.contains(crate_name) {
                broken.push(format!("{file} names {crate_name}"));
            }
        }
    }
    assert!(broken.is_empty(), "{broken:#?}");
}
