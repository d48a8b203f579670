//! The layering of `src/`, read from its `use` lines: every top-level unit
//! (a folder or a loose file of `src/`) has a place in [`LAYERS`], may use
//! only units of lower layers, and the files inside one folder do not use
//! each other in a cycle. A new folder has to be given its place here.
//!
//! The checker is text only (no rustc): it follows `crate::`, `uavdiag::`,
//! `super::` and `self::` paths, braces included, outside comments and
//! outside the `#[cfg(test)] mod` at the end of a file.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Bottom to top. A unit may use the units of the layers before its own.
const LAYERS: &[&[&str]] = &[
    // The vocabulary: the 16 variables and the classes.
    &["variables", "classes"],
    // A flight's series of samples; the association graph of the variables.
    &["series", "graph"],
    // Fault formulas on a series; the MAVLink link (transport only).
    &["faults", "link"],
    // The stages that need no model: samples from telemetry, the simulator,
    // figures.
    &["telemetry", "sim", "plot"],
    // The network and its engine (on telemetry windows); logs (imported
    // through telemetry).
    &["model", "logs"],
    // From inferences to a diagnosis, with no socket.
    &["diagnosis"],
    // The two users of the pipeline: the daemon and training.
    &["daemon", "training"],
    // Vehicles without hardware (they talk to a daemon); the fuzz targets
    // (they drive the daemon's parsers).
    &["vehicle", "fuzzing"],
    // A real autopilot (ArduPilot SITL) flown, recorded, faulted and scored
    // (the demo's timeline and score, the vehicle's field faults).
    &["autopilot"],
    // The subcommands, and the binary that dispatches them.
    &["cli"],
    &["main"],
];

/// A module path inside the crate: `["telemetry", "resample"]`; `[]` is lib.rs.
type ModPath = Vec<String>;

/// Files of a source tree: path relative to `src/` (with `/`) → text.
type Tree = BTreeMap<String, String>;

fn module_of(rel: &str) -> Option<ModPath> {
    let stem = rel.strip_suffix(".rs")?;
    let mut parts: ModPath = stem.split('/').map(str::to_string).collect();
    if parts.first().map(String::as_str) == Some("bin") {
        return None;
    }
    if parts.last().map(String::as_str) == Some("mod") {
        parts.pop();
    }
    if parts == ["lib"] {
        parts.clear();
    }
    Some(parts)
}

/// Source text without comments and without the trailing test module.
fn code_of(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("/*") {
        out.push_str(&rest[..i]);
        rest = rest[i..].find("*/").map_or("", |j| &rest[i + j + 2..]);
    }
    out.push_str(rest);
    let mut code: String = out
        .lines()
        .map(|l| l.find("//").map_or(l, |i| &l[..i]))
        .collect::<Vec<_>>()
        .join("\n");
    if let Some(i) = code.find("#[cfg(test)]\nmod ") {
        code.truncate(i);
    }
    code
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Parses `a::b::{c, d::{self, e}}` at the start of `s` into full paths
/// (`[a,b,c]`, `[a,b,d]`, `[a,b,d,e]`), each prefixed with `prefix`.
fn parse_tree(s: &[char], i: &mut usize, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let skip_ws = |i: &mut usize| {
        while *i < s.len() && s[*i].is_whitespace() {
            *i += 1;
        }
    };
    let mut path = prefix.to_vec();
    loop {
        skip_ws(i);
        if *i < s.len() && s[*i] == '{' {
            *i += 1;
            loop {
                skip_ws(i);
                if *i >= s.len() {
                    return;
                }
                if s[*i] == '}' {
                    *i += 1;
                    return;
                }
                if s[*i] == ',' {
                    *i += 1;
                    continue;
                }
                let before = *i;
                parse_tree(s, i, &path, out);
                if *i == before {
                    *i += 1; // not a path (`*`, a stray token): step over it
                }
            }
        }
        let start = *i;
        while *i < s.len() && is_ident(s[*i]) {
            *i += 1;
        }
        if *i == start {
            if path.len() > prefix.len() {
                out.push(path);
            }
            return;
        }
        let word: String = s[start..*i].iter().collect();
        if word != "self" {
            path.push(word);
        }
        skip_ws(i);
        if *i + 1 < s.len() && s[*i] == ':' && s[*i + 1] == ':' {
            *i += 2;
        } else {
            out.push(path);
            return;
        }
    }
}

/// Every crate-internal path `code` names, as absolute module paths.
fn references(code: &str, module: &[String]) -> Vec<ModPath> {
    let s: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let at_word = i == 0 || !(is_ident(s[i - 1]) || s[i - 1] == ':');
        let head = ["crate", "uavdiag", "super", "self"].into_iter().find(|h| {
            let h: Vec<char> = h.chars().collect();
            s[i..].starts_with(&h) && s[i + h.len()..].starts_with(&[':', ':'])
        });
        let Some(head) = head.filter(|_| at_word) else {
            i += 1;
            continue;
        };
        i += head.len() + 2;
        let base: ModPath = match head {
            "crate" | "uavdiag" => Vec::new(),
            "super" => module[..module.len().saturating_sub(1)].to_vec(),
            _ => module.to_vec(),
        };
        let mut found = Vec::new();
        parse_tree(&s, &mut i, &[], &mut found);
        for mut p in found {
            let mut base = base.clone();
            while p.first().map(String::as_str) == Some("super") {
                p.remove(0);
                base.pop();
            }
            base.extend(p);
            out.push(base);
        }
    }
    out
}

/// The longest prefix of `path` that is a module of the tree.
fn resolve<'a>(path: &[String], modules: &'a BTreeMap<ModPath, String>) -> Option<&'a ModPath> {
    (1..=path.len())
        .rev()
        .find_map(|k| modules.get_key_value(&path[..k]).map(|(m, _)| m))
}

/// File-level edges: module → modules it uses.
fn edges(
    tree: &Tree,
) -> (
    BTreeMap<ModPath, String>,
    BTreeMap<ModPath, BTreeSet<ModPath>>,
) {
    let modules: BTreeMap<ModPath, String> = tree
        .keys()
        .filter_map(|rel| module_of(rel).map(|m| (m, rel.clone())))
        .collect();
    let mut adj: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
    for (m, rel) in &modules {
        for r in references(&code_of(&tree[rel]), m) {
            if let Some(t) = resolve(&r, &modules) {
                if t != m && !t.is_empty() {
                    adj.entry(m.clone()).or_default().insert(t.clone());
                }
            }
        }
    }
    (modules, adj)
}

/// Strongly connected components of more than one node (Tarjan).
fn cycles(nodes: &[ModPath], adj: &BTreeMap<ModPath, BTreeSet<ModPath>>) -> Vec<Vec<ModPath>> {
    struct State<'a> {
        adj: &'a BTreeMap<ModPath, BTreeSet<ModPath>>,
        inside: BTreeSet<&'a ModPath>,
        index: BTreeMap<&'a ModPath, usize>,
        low: BTreeMap<&'a ModPath, usize>,
        stack: Vec<&'a ModPath>,
        out: Vec<Vec<ModPath>>,
    }
    fn go<'a>(v: &'a ModPath, st: &mut State<'a>) {
        let n = st.index.len();
        st.index.insert(v, n);
        st.low.insert(v, n);
        st.stack.push(v);
        for w in st.adj.get(v).into_iter().flatten() {
            if !st.inside.contains(w) {
                continue;
            }
            if !st.index.contains_key(w) {
                go(w, st);
                let lw = st.low[w];
                let lv = st.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if st.stack.contains(&w) {
                let iw = st.index[w];
                let lv = st.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if st.low[v] == st.index[v] {
            let mut c = Vec::new();
            while let Some(w) = st.stack.pop() {
                c.push(w.clone());
                if w == v {
                    break;
                }
            }
            if c.len() > 1 {
                c.sort();
                st.out.push(c);
            }
        }
    }
    let mut st = State {
        adj,
        inside: nodes.iter().collect(),
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        out: Vec::new(),
    };
    for v in nodes {
        if !st.index.contains_key(v) {
            go(v, &mut st);
        }
    }
    st.out
}

/// Everything wrong with `tree` under `layers`, one line each.
fn violations(tree: &Tree, layers: &[&[&str]]) -> Vec<String> {
    let (modules, adj) = edges(tree);
    let layer_of = |unit: &str| layers.iter().position(|l| l.contains(&unit));
    let mut out = Vec::new();
    let units: BTreeSet<&str> = modules
        .keys()
        .filter_map(|m| m.first())
        .map(String::as_str)
        .collect();
    for u in &units {
        if layer_of(u).is_none() {
            out.push(format!("src/{u}: not placed in LAYERS"));
        }
    }
    for (a, targets) in &adj {
        for b in targets {
            let (ua, ub) = (&a[0], &b[0]);
            if ua == ub {
                continue;
            }
            if let (Some(la), Some(lb)) = (layer_of(ua), layer_of(ub)) {
                if lb >= la {
                    out.push(format!(
                        "{} uses {} (layer {la} may use only layers below it, not layer {lb})",
                        modules[a],
                        b.join("::")
                    ));
                }
            }
        }
    }
    // Inside each folder: its direct files and subfolders, edges into the
    // folder's own mod.rs left out (`use super::X` of a re-export).
    let folders: BTreeSet<ModPath> = modules
        .keys()
        .filter(|m| m.len() >= 2)
        .map(|m| m[..m.len() - 1].to_vec())
        .collect();
    for folder in &folders {
        let child = |m: &ModPath| {
            (m.len() > folder.len() && m.starts_with(folder)).then(|| m[..=folder.len()].to_vec())
        };
        let mut local: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
        for (a, targets) in &adj {
            let Some(ca) = child(a) else { continue };
            for b in targets {
                if let Some(cb) = child(b) {
                    if cb != ca {
                        local.entry(ca.clone()).or_default().insert(cb);
                    }
                }
            }
        }
        let nodes: Vec<ModPath> = modules
            .keys()
            .filter_map(child)
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        for c in cycles(&nodes, &local) {
            let names: Vec<String> = c.iter().map(|m| m.join("/")).collect();
            out.push(format!(
                "cycle inside src/{}: {}",
                folder.join("/"),
                names.join(" <-> ")
            ));
        }
    }
    out
}

fn read_tree(root: &Path) -> Tree {
    let mut tree = Tree::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                tree.insert(rel, std::fs::read_to_string(&path).unwrap());
            }
        }
    }
    tree
}

#[test]
fn src_is_layered_without_cycles() {
    let tree = read_tree(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    assert!(tree.len() > 50, "read only {} files of src/", tree.len());
    let bad = violations(&tree, LAYERS);
    assert!(
        bad.is_empty(),
        "src/ breaks its layering:\n{}",
        bad.join("\n")
    );
}

/// A tiny tree: `a` at the bottom, `b` above it, `c` at the top.
fn tiny(files: &[(&str, &str)]) -> Tree {
    let mut tree: Tree = [("lib.rs", "pub mod a;\npub mod b;\npub mod c;\n")]
        .into_iter()
        .chain(files.iter().copied())
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    for f in ["a.rs", "b/mod.rs", "c.rs"] {
        tree.entry(f.to_string()).or_default();
    }
    tree
}

const TINY: &[&[&str]] = &[&["a"], &["b"], &["c"]];

#[test]
fn checker_passes_a_tree_that_uses_only_downward() {
    let tree = tiny(&[
        ("b/mod.rs", "pub mod x;\npub mod y;\npub use x::X;\n"),
        ("b/x.rs", "use crate::a::A;\nuse super::y::Y;\n"),
        (
            "b/y.rs",
            "use super::X; // a re-export through mod.rs is no cycle\n",
        ),
        ("c.rs", "use crate::{a::A, b::{self, x::X}};\n"),
    ]);
    assert_eq!(violations(&tree, TINY), Vec::<String>::new());
}

#[test]
fn checker_finds_an_upward_import_even_inside_braces() {
    let tree = tiny(&[("a.rs", "use crate::{b::{self}, c::C};\n")]);
    let bad = violations(&tree, TINY);
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(bad[0].starts_with("a.rs uses b (layer 0"), "{bad:?}");
    assert!(bad[1].starts_with("a.rs uses c (layer 0"), "{bad:?}");
}

#[test]
fn checker_finds_a_sideways_import_and_an_unplaced_unit() {
    let tree = tiny(&[("b/mod.rs", "use crate::d::D;\n"), ("d.rs", "")]);
    let layers: &[&[&str]] = &[&["a"], &["b", "d"], &["c"]];
    let bad = violations(&tree, layers);
    assert_eq!(
        bad,
        ["b/mod.rs uses d (layer 1 may use only layers below it, not layer 1)"]
    );
    let bad = violations(&tree, TINY);
    assert_eq!(bad, ["src/d: not placed in LAYERS"]);
}

#[test]
fn checker_finds_a_cycle_inside_a_folder_through_super_and_self() {
    let tree = tiny(&[
        ("b/mod.rs", "pub mod x;\npub mod y;\npub mod z;\n"),
        ("b/x.rs", "use super::y::Y;\n"),
        ("b/y.rs", "fn f() { crate::b::z::g() }\n"),
        ("b/z.rs", "use super::super::b::x;\n"),
    ]);
    assert_eq!(
        violations(&tree, TINY),
        ["cycle inside src/b: b/x <-> b/y <-> b/z"]
    );
}

#[test]
fn checker_ignores_comments_and_the_test_module() {
    let tree = tiny(&[(
        "a.rs",
        "//! see [`crate::c`]\n/* crate::b::X */\nfn f() {} // crate::c::g()\n#[cfg(test)]\nmod tests {\n    use crate::c::C;\n}\n",
    )]);
    assert_eq!(violations(&tree, TINY), Vec::<String>::new());
}
