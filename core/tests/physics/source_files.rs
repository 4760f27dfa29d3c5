//! What both architecture tests need (`core/tests/physics/tidy.rs` and the package's
//! `tests/it/tidy.rs`, which includes this file by path), written once: the walk of a
//! source tree and the rules every source file keeps.

use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, recursively.
pub(crate) fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Every file starts with a `//!` saying what it is for, and no test hides behind
/// `should_panic` or `ignore`.
pub(crate) fn assert_documented_and_nothing_hidden(files: &[PathBuf]) {
    for f in files {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(
            text.starts_with("//!"),
            "{} must start with a //! doc",
            f.display()
        );
        // Spelled in two halves so this file does not match itself.
        for word in [concat!("#[should", "_panic"), concat!("#[ig", "nore")] {
            assert!(!text.contains(word), "{} uses {word}", f.display());
        }
    }
}
