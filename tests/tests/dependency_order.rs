//! The crate graph points one way only: a crate depends only on crates before it in
//! mesh-io → fem-operators → spectral → fmap → learning → vector-flow → shape-diff → reconstruct.
//!
//! `cli` may use every library crate; `test-support` is a dev-dependency only and depends only
//! on mesh-io; `viz` (renderings and plots) depends only on mesh-io and is used only by the tools
//! on top (cli, xtask, tests, benches), never by a library crate of the list. Any other crate
//! under `crates/` must be added to [`ORDER`] first: a new edge in
//! the graph is a design decision, not an accident.

use std::path::{Path, PathBuf};

/// The library crates, in dependency order.
const ORDER: [&str; 8] = [
    "opsurf-mesh-io",
    "opsurf-fem-operators",
    "opsurf-spectral",
    "opsurf-fmap",
    "opsurf-learning",
    "opsurf-vector-flow",
    "opsurf-shape-diff",
    "opsurf-reconstruct",
];
const CLI: &str = "opsurf-cli";
const TEST_SUPPORT: &str = "opsurf-test-support";
const VIZ: &str = "opsurf-viz";

/// The internal dependencies of one manifest: `(table, dependency package name)`.
fn internal_deps(manifest: &toml::Table) -> Vec<(String, String)> {
    let mut tables: Vec<(String, &toml::Table)> = Vec::new();
    for kind in ["dependencies", "dev-dependencies", "build-dependencies"] {
        if let Some(t) = manifest.get(kind).and_then(toml::Value::as_table) {
            tables.push((kind.to_owned(), t));
        }
        if let Some(targets) = manifest.get("target").and_then(toml::Value::as_table) {
            for (cfg, target) in targets {
                if let Some(t) = target.get(kind).and_then(toml::Value::as_table) {
                    tables.push((format!("target.{cfg}.{kind}"), t));
                }
            }
        }
    }
    let mut deps = Vec::new();
    for (kind, table) in tables {
        for (key, value) in table {
            // A renamed dependency names its package in `package = "..."`.
            let name = value.get("package").and_then(toml::Value::as_str).unwrap_or(key);
            if name.starts_with("opsurf-") {
                deps.push((kind.clone(), name.to_owned()));
            }
        }
    }
    deps
}

/// Every violation of the dependency rule in one crate's manifest.
fn violations(manifest: &toml::Table) -> Vec<String> {
    let Some(name) = manifest.get("package").and_then(|p| p.get("name")).and_then(toml::Value::as_str) else {
        return vec!["manifest without [package] name".to_owned()];
    };
    let position = ORDER.iter().position(|&c| c == name);
    if position.is_none() && name != CLI && name != TEST_SUPPORT && name != VIZ {
        return vec![format!("{name} is not in the dependency order list; add it there first")];
    }
    let mut errors = Vec::new();
    for (kind, dep) in internal_deps(manifest) {
        if dep == TEST_SUPPORT {
            if !kind.ends_with("dev-dependencies") {
                errors.push(format!("{name} uses {dep} in [{kind}]; it is a dev-dependency only"));
            }
            continue;
        }
        if name == TEST_SUPPORT || name == VIZ {
            if dep != "opsurf-mesh-io" {
                errors.push(format!("{name} depends on {dep}; it may depend only on opsurf-mesh-io"));
            }
            continue;
        }
        if dep == VIZ {
            if name != CLI {
                errors.push(format!("{name} depends on {dep}; only the tools on top may use it"));
            }
            continue;
        }
        let Some(dep_position) = ORDER.iter().position(|&c| c == dep) else {
            errors.push(format!("{name} depends on {dep}, which is not a library crate of the list"));
            continue;
        };
        if let Some(position) = position
            && dep_position >= position
        {
            errors.push(format!("{name} depends on {dep} in [{kind}]: the edge points forward"));
        }
    }
    errors
}

fn crate_manifests() -> Vec<PathBuf> {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("crates");
    let mut manifests: Vec<PathBuf> = std::fs::read_dir(&crates)
        .expect("crates/ is readable")
        .map(|e| e.expect("directory entry").path().join("Cargo.toml"))
        .filter(|p| p.is_file())
        .collect();
    manifests.sort();
    manifests
}

#[test]
fn no_crate_depends_forward() {
    let manifests = crate_manifests();
    assert!(manifests.len() >= 3, "expected the crates under crates/, found {manifests:?}");
    let mut errors = Vec::new();
    for path in &manifests {
        let text = std::fs::read_to_string(path).expect("manifest is readable");
        let manifest: toml::Table = text.parse().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        errors.extend(violations(&manifest).into_iter().map(|e| format!("{}: {e}", path.display())));
    }
    assert!(errors.is_empty(), "dependency order violated:\n{}", errors.join("\n"));
}

fn parse(text: &str) -> toml::Table {
    text.parse().expect("test manifest parses")
}

#[test]
fn the_checker_catches_each_kind_of_violation() {
    // A backward edge is fine.
    let ok = parse(
        "[package]\nname = \"opsurf-spectral\"\n[dependencies]\nopsurf-mesh-io.workspace = true\n\
         [dev-dependencies]\nopsurf-test-support.workspace = true\n",
    );
    assert_eq!(violations(&ok), Vec::<String>::new());
    // A forward edge, also through a rename or a target-specific table.
    let forward =
        parse("[package]\nname = \"opsurf-fem-operators\"\n[dependencies]\nopsurf-spectral = \"0.1\"\n");
    assert!(violations(&forward)[0].contains("points forward"));
    let renamed = parse(
        "[package]\nname = \"opsurf-mesh-io\"\n[target.'cfg(unix)'.dev-dependencies]\n\
         ops = { package = \"opsurf-fmap\", path = \"x\" }\n",
    );
    assert!(violations(&renamed)[0].contains("opsurf-fmap"));
    // A self edge.
    let selfish = parse("[package]\nname = \"opsurf-fmap\"\n[dev-dependencies]\nopsurf-fmap = \"0.1\"\n");
    assert_eq!(violations(&selfish).len(), 1);
    // test-support as a normal dependency, or depending beyond mesh-io.
    let ts_normal =
        parse("[package]\nname = \"opsurf-fmap\"\n[dependencies]\nopsurf-test-support = \"0.1\"\n");
    assert!(violations(&ts_normal)[0].contains("dev-dependency only"));
    let ts_up =
        parse("[package]\nname = \"opsurf-test-support\"\n[dependencies]\nopsurf-spectral = \"0.1\"\n");
    assert!(violations(&ts_up)[0].contains("only on opsurf-mesh-io"));
    // viz beyond mesh-io, or used by a library crate.
    let viz_up = parse("[package]\nname = \"opsurf-viz\"\n[dependencies]\nopsurf-fmap = \"0.1\"\n");
    assert!(violations(&viz_up)[0].contains("only on opsurf-mesh-io"));
    let viz_used = parse("[package]\nname = \"opsurf-fmap\"\n[dev-dependencies]\nopsurf-viz = \"0.1\"\n");
    assert!(violations(&viz_used)[0].contains("only the tools on top"));
    // An unlisted crate.
    let unlisted = parse("[package]\nname = \"opsurf-newthing\"\n");
    assert!(violations(&unlisted)[0].contains("not in the dependency order list"));
    // The CLI may use everything.
    let cli = parse("[package]\nname = \"opsurf-cli\"\n[dependencies]\nopsurf-reconstruct = \"0.1\"\n");
    assert_eq!(violations(&cli), Vec::<String>::new());
}
