//! Architecture rules as a test (rust-analyzer's `tidy.rs`, rapier's grep deny-list):
//! `quadsim-core` does no I/O, reads no clock or environment, spawns no thread and knows
//! no wire format (not even its field paths); no file imports, through any chain, a file
//! that imports it back; every source file says what it is for; no test hides behind
//! `should_panic` or `ignore`.

use std::path::Path;

use crate::source_files::{
    assert_documented_and_nothing_hidden, assert_spells_no_path_under, import_circles, rust_files,
};

#[test]
fn core_sources_do_no_io() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    assert!(files.len() > 10);
    let forbidden = [
        "std::fs",
        "std::net",
        "std::env",
        "std::process",
        "std::thread",
        "println!",
        "eprintln!",
        "print!(",
        "Instant::",
        "SystemTime",
        "serde",
        "tokio",
        "thread_rng",
        "static mut",
    ];
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for word in forbidden {
            assert!(!text.contains(word), "{} mentions `{word}`", f.display());
        }
    }
    // The core names no field of any file format (the package's tidy test holds the core
    // to every section its schema has, later ones included).
    assert_spells_no_path_under(
        &files,
        &[
            "name",
            "vehicle",
            "initial",
            "planner",
            "obstacles",
            "controller",
            "simulation",
            "disturbances",
            "wind",
            "estimator",
        ],
    );
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .unwrap()
        .split("\n[")
        .next()
        .unwrap();
    for line in deps.lines().filter(|l| !l.trim().is_empty()) {
        let name = line.split(['.', '=', ' ']).next().unwrap();
        assert!(
            ["nalgebra", "thiserror"].contains(&name),
            "unexpected core dependency {name}"
        );
    }
}

#[test]
fn sources_and_tests_say_what_they_are_for_and_hide_no_test() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("tests"), &mut files);
    rust_files(&root.join("src"), &mut files);
    rust_files(&root.join("benches"), &mut files);
    assert_documented_and_nothing_hidden(&files);
}

/// The core's file-level import graph has no circle (the package's tidy test holds `src/`
/// to the same rule).
#[test]
fn the_core_has_no_import_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let circles = import_circles(&src);
    assert!(circles.is_empty(), "import circles: {circles:#?}");
}
