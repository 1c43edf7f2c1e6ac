//! The shape rules a newcomer relies on, checked on the sources themselves: no source file
//! over 700 lines (its test module aside), no function over 120 lines, and no circle of
//! imports between the modules of a crate. `cargo xtask hygiene` prints what breaks them,
//! and a unit test runs the same check in `cargo test --workspace`.
//!
//! The scan is lexical, not a parse: comments, strings and character literals are blanked
//! first, so a doc link or a message that names `crate::x` is no import. That suffices for
//! rustfmt-formatted code, which this workspace is.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

/// Longest source file, its `#[cfg(test)]` module aside.
pub const MAX_FILE_LINES: usize = 700;
/// Longest function, from its `fn` line to its closing brace.
pub const MAX_FN_LINES: usize = 120;

/// One broken rule, with where.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Finding(pub String);

/// `cargo xtask hygiene`: prints every finding; an error when there is one.
pub fn run(root: &Path) -> Result<()> {
    let findings = check(root)?;
    for f in &findings {
        println!("{}", f.0);
    }
    if !findings.is_empty() {
        bail!("{} hygiene findings", findings.len());
    }
    println!("hygiene: every file, function and crate in order");
    Ok(())
}

/// Every finding in the workspace at `root`: the crates under `crates/` and `xtask/`.
pub fn check(root: &Path) -> Result<Vec<Finding>> {
    let mut findings = Vec::new();
    for krate in crate_dirs(root)? {
        for file in rust_files(&krate)? {
            let text = std::fs::read_to_string(&file)?;
            let code = blank_comments_and_strings(&text);
            let shown = file
                .strip_prefix(root)
                .unwrap_or(&file)
                .display()
                .to_string();
            if file.starts_with(krate.join("src")) {
                let lines = lines_before_tests(&code);
                if lines > MAX_FILE_LINES {
                    findings.push(Finding(format!(
                        "{shown}: {lines} lines before its tests (at most {MAX_FILE_LINES})"
                    )));
                }
            }
            for (name, line, length) in long_functions(&code) {
                findings.push(Finding(format!(
                    "{shown}:{line}: fn {name} is {length} lines (at most {MAX_FN_LINES})"
                )));
            }
        }
        let src = krate.join("src");
        if src.is_dir() {
            for circle in import_circles(&src)? {
                let name = krate.file_name().unwrap_or_default().to_string_lossy();
                findings.push(Finding(format!(
                    "{name}: modules import each other in a circle: {}",
                    circle.join(" -> ")
                )));
            }
        }
    }
    findings.sort();
    Ok(findings)
}

/// Functions longer than [`MAX_FN_LINES`]: (name, first line, length).
fn long_functions(code: &str) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    // Open functions: name, first line, the brace depth outside them, whether the body began.
    let mut open: Vec<(String, usize, usize, bool)> = Vec::new();
    let mut depth = 0usize;
    for (i, line) in code.lines().enumerate() {
        if let Some(name) = fn_name(line) {
            open.push((name, i, depth, false));
        }
        for c in line.chars() {
            match c {
                '{' => {
                    if let Some(f) = open.last_mut()
                        && !f.3
                        && f.2 == depth
                    {
                        f.3 = true;
                    }
                    depth += 1;
                }
                '}' => {
                    depth = depth.saturating_sub(1);
                    if open.last().is_some_and(|f| f.3 && f.2 == depth) {
                        let (name, start, _, _) = open.pop().expect("checked above");
                        let length = i - start + 1;
                        if length > MAX_FN_LINES {
                            out.push((name, start + 1, length));
                        }
                    }
                }
                _ => {}
            }
        }
        // A declaration without a body (a trait's method).
        if line.trim_end().ends_with(';') && open.last().is_some_and(|f| !f.3 && f.2 == depth) {
            open.pop();
        }
    }
    out
}

/// The function a line starts, if it does: `fn name`, after any visibility and qualifiers.
fn fn_name(line: &str) -> Option<String> {
    let mut words = line.split_whitespace().peekable();
    while let Some(w) = words.next() {
        match w {
            "fn" => {
                let name: String = words
                    .next()?
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                return (!name.is_empty()).then_some(name);
            }
            "const" | "async" | "unsafe" | "extern" | "default" => {}
            w if w.starts_with("pub") => {}
            w if w.starts_with('"') => {}
            _ => return None,
        }
    }
    None
}

/// Lines before the file's test module: a top-level `#[cfg(test)]` on a `mod` (all of them
/// without one). A `#[cfg(test)]` on anything else (an `impl` of test helpers) counts.
fn lines_before_tests(code: &str) -> usize {
    let lines: Vec<&str> = code.lines().collect();
    (0..lines.len())
        .find(|&i| {
            lines[i].starts_with("#[cfg(test)]")
                && lines[i + 1..]
                    .iter()
                    .find(|l| !l.trim_start().starts_with("#["))
                    .is_some_and(|l| l.starts_with("mod ") || l.starts_with("pub mod "))
        })
        .unwrap_or(lines.len())
}

/// Circles among the modules of the crate whose `src` is given, each as the module names
/// around it. Modules are its files; a reference from one module to another (`crate::a::b`,
/// `super::c`) outside its test module is an edge between the two siblings below their
/// common parent, so a child using its parent is none.
fn import_circles(src: &Path) -> Result<Vec<Vec<String>>> {
    let mut modules: BTreeMap<Vec<String>, PathBuf> = BTreeMap::new();
    for file in rust_files(src)? {
        if let Some(path) = module_path(src, &file) {
            modules.insert(path, file);
        }
    }
    let known: BTreeSet<Vec<String>> = modules.keys().cloned().collect();
    // Edges between siblings, grouped by their parent.
    let mut graphs: BTreeMap<Vec<String>, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for (from, file) in &modules {
        let code = blank_comments_and_strings(&std::fs::read_to_string(file)?);
        // A test module may look anywhere: only what the crate is built of counts.
        let built: String = code
            .lines()
            .take(lines_before_tests(&code))
            .collect::<Vec<_>>()
            .join("\n");
        for to in references(&built, from) {
            let Some(to) = longest_module(&to, &known) else {
                continue;
            };
            let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
            if let (Some(a), Some(b)) = (from.get(common), to.get(common)) {
                graphs
                    .entry(from[..common].to_vec())
                    .or_default()
                    .entry(a.clone())
                    .or_default()
                    .insert(b.clone());
            }
        }
    }
    let mut circles = Vec::new();
    for (parent, graph) in graphs {
        for mut circle in circles_in(&graph) {
            for m in &mut circle {
                *m = parent
                    .iter()
                    .chain([&*m])
                    .cloned()
                    .collect::<Vec<_>>()
                    .join("::");
            }
            circles.push(circle);
        }
    }
    Ok(circles)
}

/// The module paths a module's code names, resolved from `crate::` and `super::`. A name
/// re-exported at the crate root (`crate::Trainer`) names no module and gives no edge, and
/// `super::` inside an inline `mod` is read from the file's module: both can hide a circle.
fn references(code: &str, from: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    for (start, _) in code
        .match_indices("crate::")
        .chain(code.match_indices("super::"))
    {
        // Whole words only (not `energymap_crate::`), and `super::` not inside `crate::`.
        if start > 0 && (bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'_') {
            continue;
        }
        let rest = &code[start..];
        let mut base: Vec<String> = Vec::new();
        let mut tail = rest;
        if let Some(t) = tail.strip_prefix("crate::") {
            tail = t;
        } else {
            // super:: (possibly repeated), relative to this module.
            base = from.to_vec();
            while let Some(t) = tail.strip_prefix("super::") {
                base.pop();
                tail = t;
            }
        }
        for path in path_heads(tail) {
            let mut p = base.clone();
            p.extend(path);
            out.push(p);
        }
    }
    out
}

/// The paths a `use` tail names: `a::b::C` gives [a, b, C]; `{a, b::{c, d}}` gives
/// [a], [b, c] and [b, d].
fn path_heads(tail: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    heads_into(tail.trim_start(), Vec::new(), &mut out);
    out
}

/// [`path_heads`] below `prefix`; returns the rest of `tail` after what it read.
fn heads_into<'t>(tail: &'t str, prefix: Vec<String>, out: &mut Vec<Vec<String>>) -> &'t str {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut path = prefix;
    let mut rest = tail;
    loop {
        if let Some(inner) = rest.strip_prefix('{') {
            // A group: each comma-separated item below the path so far, groups nested.
            let mut r = inner;
            loop {
                r = heads_into(r.trim_start(), path.clone(), out).trim_start();
                match r.chars().next() {
                    Some(',') => r = &r[1..],
                    Some('}') => return &r[1..],
                    _ => return r,
                }
                if r.trim_start().starts_with('}') {
                    return &r.trim_start()[1..];
                }
            }
        }
        let id = ident(rest);
        if id.is_empty() {
            break;
        }
        rest = &rest[id.len()..];
        path.push(id);
        match rest.strip_prefix("::") {
            Some(r) => rest = r,
            None => break,
        }
    }
    // `self` inside a group names the group's own path.
    if path.last().is_some_and(|p| p == "self") {
        path.pop();
    }
    if !path.is_empty() {
        out.push(path);
    }
    rest
}

/// The longest prefix of `path` that is a module of the crate.
fn longest_module(path: &[String], known: &BTreeSet<Vec<String>>) -> Option<Vec<String>> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|p| known.contains(p))
}

/// Every elementary circle's members, each circle once, from its smallest member.
fn circles_in(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    let mut found = BTreeSet::new();
    for start in graph.keys() {
        let mut stack = vec![(start.clone(), vec![start.clone()])];
        while let Some((node, path)) = stack.pop() {
            for next in graph.get(&node).into_iter().flatten() {
                if next == start {
                    let mut circle = path.clone();
                    let min = circle
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, m)| *m)
                        .map_or(0, |(i, _)| i);
                    circle.rotate_left(min);
                    found.insert(circle);
                } else if !path.contains(next) && next > start {
                    let mut longer = path.clone();
                    longer.push(next.clone());
                    stack.push((next.clone(), longer));
                }
            }
        }
    }
    found
        .into_iter()
        .map(|mut c: Vec<String>| {
            c.push(c[0].clone());
            c
        })
        .collect()
}

/// A file's module path below `src` (`lib.rs`/`main.rs` are the root, `a/mod.rs` is `a`);
/// `None` for a file that is no module (a binary under `src/bin`).
fn module_path(src: &Path, file: &Path) -> Option<Vec<String>> {
    let rel = file.strip_prefix(src).ok()?;
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.first().is_some_and(|p| p == "bin") {
        return None;
    }
    let last = parts.pop()?;
    let stem = last.strip_suffix(".rs")?;
    if !(stem == "mod" || (parts.is_empty() && (stem == "lib" || stem == "main"))) {
        parts.push(stem.to_string());
    }
    Some(parts)
}

/// The crates to check: every folder under `crates/`, and `xtask`.
fn crate_dirs(root: &Path) -> Result<Vec<PathBuf>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join("crates"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    dirs.push(root.join("xtask"));
    dirs.sort();
    Ok(dirs)
}

/// Every `.rs` file below `dir`, build outputs aside.
fn rust_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d)? {
            let path = entry?.path();
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            if path.is_dir() {
                if name != "target" && !name.starts_with('.') {
                    todo.push(path);
                }
            } else if name.ends_with(".rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// `code` with comments, string and character literals replaced by spaces (line breaks
/// kept), so braces and paths in them count for nothing.
fn blank_comments_and_strings(code: &str) -> String {
    let chars: Vec<char> = code.chars().collect();
    let mut out = String::with_capacity(code.len());
    let mut i = 0;
    let blank = |c: char| if c == '\n' { '\n' } else { ' ' };
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < chars.len() {
                if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(blank(chars[i]));
                    i += 1;
                }
            }
        } else if c == 'r' && (next == Some('#') || next == Some('"')) && raw_string_at(&chars, i) {
            // A raw string: r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while chars.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if chars.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let close: Vec<char> = std::iter::once('"')
                .chain(std::iter::repeat_n('#', hashes))
                .collect();
            let mut k = j + 1;
            while k < chars.len() && !chars[k..].starts_with(&close) {
                k += 1;
            }
            let end = (k + close.len()).min(chars.len());
            for &ch in &chars[i..end] {
                out.push(blank(ch));
            }
            i = end;
        } else if c == '"' {
            out.push(' ');
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                if chars[i] == '\\' {
                    out.push(' ');
                    i += 1;
                }
                if i < chars.len() {
                    out.push(blank(chars[i]));
                    i += 1;
                }
            }
            out.push(' ');
            i += 1;
        } else if c == '\'' && is_char_literal(&chars, i) {
            let end = char_literal_end(&chars, i);
            for _ in i..end {
                out.push(' ');
            }
            i = end;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// Whether the `r` at `i` opens a raw string (`r"`, `r#"`, or a byte string's `br"`), not the
/// end of an identifier.
fn raw_string_at(chars: &[char], i: usize) -> bool {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    match i.checked_sub(1).map(|j| chars[j]) {
        None => true,
        Some('b') => i < 2 || !ident(chars[i - 2]),
        Some(c) => !ident(c),
    }
}

/// Whether the quote at `i` opens a character literal (`'a'`, `'\n'`, `'{'`), not a lifetime.
fn is_char_literal(chars: &[char], i: usize) -> bool {
    matches!(
        (chars.get(i + 1), chars.get(i + 2)),
        (Some('\\'), _) | (Some(_), Some('\''))
    )
}

fn char_literal_end(chars: &[char], i: usize) -> usize {
    let mut j = i + 1;
    if chars.get(j) == Some(&'\\') {
        j += 2;
    } else {
        j += 1;
    }
    while j < chars.len() && chars[j] != '\'' {
        j += 1;
    }
    (j + 1).min(chars.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workspace_keeps_its_shape() {
        let findings = check(&crate::workspace_root()).unwrap();
        assert!(
            findings.is_empty(),
            "{}",
            findings
                .iter()
                .map(|f| f.0.as_str())
                .collect::<Vec<_>>()
                .join("\n")
        );
    }

    #[test]
    fn a_long_function_and_a_circle_are_found() {
        let body = "    let x = 1;\n".repeat(MAX_FN_LINES);
        let code = format!("fn short() {{}}\npub(crate) fn long() {{\n{body}}}\n");
        assert_eq!(
            long_functions(&code),
            [("long".to_string(), 2, MAX_FN_LINES + 2)]
        );
        // Braces in strings and comments count for nothing.
        let tricky = blank_comments_and_strings("fn f() { let s = \"}}\"; // }\n let c = '}'; }");
        assert_eq!(tricky.matches('}').count(), 1, "{tricky}");
        let raw = blank_comments_and_strings("let b = br#\"}\"#; }");
        assert_eq!(raw.matches('}').count(), 1, "{raw}");
        assert_eq!(
            path_heads("{b, c::{self, a::{X, Y}}};"),
            [
                vec!["b"],
                vec!["c"],
                vec!["c", "a", "X"],
                vec!["c", "a", "Y"]
            ]
            .map(|p| p.into_iter().map(String::from).collect::<Vec<_>>())
        );

        let dir = tempfile::tempdir().unwrap();
        let src = dir.path();
        std::fs::create_dir_all(src.join("a")).unwrap();
        std::fs::write(src.join("lib.rs"), "mod a;\nmod b;\n").unwrap();
        std::fs::write(src.join("a/mod.rs"), "mod c;\nuse crate::b::Thing;\n").unwrap();
        std::fs::write(src.join("a/c.rs"), "use super::super::b;\n").unwrap();
        std::fs::write(
            src.join("b.rs"),
            "/// [`crate::a`]\nuse crate::{a::X, b};\n",
        )
        .unwrap();
        assert_eq!(
            import_circles(src).unwrap(),
            [vec!["a".to_string(), "b".into(), "a".into()]]
        );
        // A child using its parent is no circle.
        std::fs::write(src.join("b.rs"), "pub struct Thing;\n").unwrap();
        assert!(import_circles(src).unwrap().is_empty());
    }
}
