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

/// No file spells a JSON path under any of `sections` (`"vehicle.…`, `"obstacles[…`): the
/// core names a problem's field with a typed enum, and the wire layer maps it to a path.
pub(crate) fn assert_spells_no_path_under(files: &[PathBuf], sections: &[&str]) {
    for f in files {
        let text = std::fs::read_to_string(f).unwrap();
        for section in sections {
            for after in ['.', '['] {
                let path = format!("\"{section}{after}");
                assert!(
                    !text.contains(&path),
                    "{} spells the path {path}…: name fields with an enum",
                    f.display()
                );
            }
        }
    }
}

/// The module a file is, as a path from the crate root (`["scenario", "wire", "vehicle"]`;
/// a folder's `mod.rs` is the folder; the root's `lib.rs` is `[]`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib")) {
        parts.pop();
    }
    parts
}

/// The file of the longest prefix of `path` that is a module of the crate at `src`.
fn file_of(src: &Path, path: &[String]) -> Option<PathBuf> {
    let mut found = None;
    let mut dir = src.to_path_buf();
    for (i, segment) in path.iter().enumerate() {
        let (file, folder) = (dir.join(format!("{segment}.rs")), dir.join(segment));
        if file.is_file() {
            found = Some(file);
        } else if folder.join("mod.rs").is_file() {
            found = Some(folder.join("mod.rs"));
        } else {
            break;
        }
        dir = folder;
        if i + 1 == path.len() {
            break;
        }
    }
    found
}

/// Every module path a piece of Rust names after `crate::`, `super::` or `self::`
/// (`use` trees with braces expanded), resolved against the module `at`; comments are
/// left out.
fn paths_named(text: &str, at: &[String]) -> Vec<Vec<String>> {
    let code: String = text
        .lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n");
    let bytes = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts_word = i == 0
            || !(bytes[i - 1].is_ascii_alphanumeric()
                || bytes[i - 1] == b'_'
                || bytes[i - 1] == b':');
        let rest = &bytes[i..];
        let base: Option<(usize, Vec<String>)> = if !starts_word {
            None
        } else if rest.starts_with(b"crate::") {
            Some((7, Vec::new()))
        } else if rest.starts_with(b"super::") {
            Some((7, at[..at.len().saturating_sub(1)].to_vec()))
        } else if rest.starts_with(b"self::") {
            Some((6, at.to_vec()))
        } else {
            None
        };
        match base {
            Some((skip, prefix)) => {
                let end = use_tree(&code, i + skip, prefix, &mut out);
                i = end.max(i + 1);
            }
            None => i += 1,
        }
    }
    out
}

/// Reads one path or `{…}` group from `code[i..]` below `prefix`, pushing each full
/// path; returns where it stopped.
fn use_tree(
    code: &str,
    mut i: usize,
    mut prefix: Vec<String>,
    out: &mut Vec<Vec<String>>,
) -> usize {
    let bytes = code.as_bytes();
    loop {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i < bytes.len() && bytes[i] == b'{' {
            i += 1;
            loop {
                i = use_tree(code, i, prefix.clone(), out);
                while i < bytes.len() && (bytes[i].is_ascii_whitespace() || bytes[i] == b',') {
                    i += 1;
                }
                if i >= bytes.len() || bytes[i] == b'}' {
                    return i + 1;
                }
            }
        }
        let start = i;
        while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
            i += 1;
        }
        let word = &code[start..i];
        match word {
            "" => {}
            "super" => {
                prefix.pop();
            }
            "self" => {}
            w => prefix.push(w.to_string()),
        }
        if bytes[i..].starts_with(b"::") {
            i += 2;
        } else {
            out.push(prefix);
            return i;
        }
    }
}

/// Every circle of the file-level import graph of the crate whose sources are under
/// `src` (`lib.rs` the root): an edge from each file to the file of each module it names
/// (a module's parent, which declares it, is no edge of the module's). Circles are given
/// as the files along them, relative to `src`.
pub(crate) fn import_circles(src: &Path) -> Vec<Vec<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.retain(|f| !f.ends_with("main.rs"));
    files.sort();
    let index = |f: &Path| files.iter().position(|g| g == f);
    let mut edges: Vec<Vec<usize>> = vec![Vec::new(); files.len()];
    for (n, f) in files.iter().enumerate() {
        let at = module_of(src, f);
        let text = std::fs::read_to_string(f).unwrap();
        // A file's unit tests (`#[cfg(test)] mod tests`, at its end) name their own file
        // as `super`; they are no part of the graph.
        let text = text.split("#[cfg(test)]").next().unwrap_or_default();
        for path in paths_named(text, &at) {
            if let Some(target) = file_of(src, &path).and_then(|t| index(&t))
                && target != n
                && !edges[n].contains(&target)
            {
                edges[n].push(target);
            }
        }
    }
    // Each strongly connected component of more than one file is a circle (Tarjan).
    struct Tarjan<'a> {
        edges: &'a [Vec<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        found: Vec<Vec<usize>>,
    }
    impl Tarjan<'_> {
        fn visit(&mut self, v: usize) {
            self.index[v] = Some(self.next);
            self.low[v] = self.next;
            self.next += 1;
            self.stack.push(v);
            self.on_stack[v] = true;
            for &w in &self.edges[v] {
                match self.index[w] {
                    None => {
                        self.visit(w);
                        self.low[v] = self.low[v].min(self.low[w]);
                    }
                    Some(iw) if self.on_stack[w] => self.low[v] = self.low[v].min(iw),
                    Some(_) => {}
                }
            }
            if Some(self.low[v]) == self.index[v] {
                let mut component = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack[w] = false;
                    component.push(w);
                    if w == v {
                        break;
                    }
                }
                if component.len() > 1 {
                    self.found.push(component);
                }
            }
        }
    }
    let mut t = Tarjan {
        edges: &edges,
        index: vec![None; files.len()],
        low: vec![0; files.len()],
        on_stack: vec![false; files.len()],
        stack: Vec::new(),
        next: 0,
        found: Vec::new(),
    };
    for v in 0..files.len() {
        if t.index[v].is_none() {
            t.visit(v);
        }
    }
    t.found
        .into_iter()
        .map(|c| {
            let mut names: Vec<String> = c
                .into_iter()
                .map(|i| files[i].strip_prefix(src).unwrap().display().to_string())
                .collect();
            names.sort();
            names
        })
        .collect()
}
