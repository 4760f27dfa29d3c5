//! Architecture rules of the package as a test (as `core/tests/physics/tidy.rs` is for the
//! core): the API's helper modules import no handler module and handler modules import no
//! other handler, so `api/` is acyclic; no file imports, through any chain, a file that
//! imports it back; every source file says what it is for; problem
//! kinds are spelled only in their table.

use std::path::Path;

#[path = "../../core/tests/physics/source_files.rs"]
mod source_files;
use source_files::{
    assert_documented_and_nothing_hidden, assert_spells_no_path_under, import_circles, rust_files,
};

const HANDLERS: &[&str] = &["jobs", "groups", "plots", "meta"];

/// The `api` modules a file names, through `super::x` or `crate::api::x`.
fn api_modules_named(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for prefix in ["super::", "crate::api::"] {
        for piece in text.split(prefix).skip(1) {
            let name: String = piece
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

#[test]
fn the_api_is_acyclic_helpers_import_no_handler_and_handlers_no_other_handler() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/api");
    let mut files = Vec::new();
    rust_files(&dir, &mut files);
    let mut checked = 0;
    for f in &files {
        let module = f.file_stem().unwrap().to_str().unwrap();
        if module == "mod" {
            continue; // the router: it names every handler, and nothing names it back
        }
        let text = std::fs::read_to_string(f).unwrap();
        // Nor through the router's re-exports: `mod.rs` names every handler, so reaching
        // back into it would close a loop.
        assert!(
            !text.contains("use super::{") && !text.contains("crate::api::{"),
            "src/api/{module}.rs imports through the router's re-exports: import the helper module"
        );
        for named in api_modules_named(&text) {
            assert!(
                !HANDLERS.contains(&named.as_str()) || named == module,
                "src/api/{module}.rs imports the handler module `{named}`: move what it needs into a helper"
            );
        }
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} modules found");
}

#[test]
fn package_sources_carry_a_module_doc_hide_no_test_and_spell_no_problem_type() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    rust_files(&root.join("tests"), &mut files);
    rust_files(&root.join("benches"), &mut files);
    assert!(files.len() > 40);
    assert_documented_and_nothing_hidden(&files);
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        // Tests spell the wire's values on purpose: they are the contract.
        if f.starts_with(root.join("src")) && !f.ends_with("src/problem.rs") {
            assert!(
                !text.contains("tag:quadsim,2026:problem"),
                "{} spells a problem type: use ProblemKind",
                f.display()
            );
        }
    }
}

/// The package's file-level import graph has no circle (as the core's, in its own tidy
/// test): a file names the module that defines what it uses, not a parent's re-export of
/// it, and two modules that need each other's items share a third instead.
#[test]
fn the_package_has_no_import_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let circles = import_circles(&src);
    assert!(
        circles.is_empty(),
        "import circles (each a set of files that reach each other): {circles:#?}"
    );
}

/// The core spells no path of the file format, under any section the scenario schema has
/// (so a section added later is covered with no edit here): it names fields with enums.
#[test]
fn the_core_spells_no_path_under_any_section_of_the_format() {
    let schema = quadsim::scenario::scenario_schema();
    let sections: Vec<&str> = schema["properties"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .filter(|k| *k != "$schema")
        .collect();
    assert!(sections.len() >= 10, "{sections:?}");
    let mut files = Vec::new();
    rust_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("core/src"),
        &mut files,
    );
    assert_spells_no_path_under(&files, &sections);
}
