//! The docs name only things that exist (issue 20, item 8): every file path, Markdown link
//! (with its `#anchor`), Rust path (`module::item`, `Type::method`, `a::{b, c}`), backticked
//! CamelCase type name and backticked `snake_case` name (a function, test, field or
//! parameter) in README.md and docs/**/*.md is looked up in the workspace, so a rename or a
//! deletion fails this test, with every stale reference listed as `file:line`, instead of
//! misleading a reader. A `snake_case` name after a backticked source file on the same line
//! (`host-sim/tests/pendant.rs` `a_faulty_link_changes_nothing`) must be that file's.
//!
//! The workspace is read as text, plain std: the checker tokenises every `.rs` file (comments
//! and string literals dropped), records what each file defines (`fn`, `struct`, `enum`,
//! `trait`, `type`, `const`, `static`, `mod`, `macro_rules!`, enum variants, struct fields),
//! what it re-exports (`pub use`) and which types it implements, and which modules each file
//! is. A path resolves segment by segment:
//!
//! - a module (a file `x.rs` or `x/mod.rs`, an inline `mod x {`, or a crate root
//!   `tutelage_core` / `host_sim`) is followed by one of its submodules or by an item its
//!   file(s) define or `pub use`;
//! - a type is followed by something defined (method, variant, field, associated item) in a
//!   file that defines or implements that type;
//! - a path whose first segment is an external crate or type is skipped ([`EXTERNAL`], each
//!   with its reason).
//!
//! File paths are tokens with a file extension or a leading top-level directory
//! (`core/...`, `docs/...`, `./run-tests`); they must exist relative to the repository root or
//! the doc's folder, and a partial path (`plan/kernel.rs`, `src/world.rs`) must be the end of
//! some existing path. Files a user creates or a run writes are in [`NOT_IN_REPO`].

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

/// First segments of paths, and whole names, that are not this workspace's, and why the docs
/// name them.
const EXTERNAL: &[(&str, &str)] = &[
    ("std", "the standard library"),
    (
        "core",
        "the core library (Rust paths; the crate folder is core/)",
    ),
    ("alloc", "the alloc library"),
    ("heapless", "a crate compared against in the docs"),
    ("postcard", "the wire's serialisation crate"),
    ("embedded_io", "the link traits a firmware implements"),
    ("embedded_storage", "the flash traits a firmware implements"),
    ("cortex_m_semihosting", "the firmware's semihosting numbers"),
    ("cortex_m", "the firmware's Cortex-M support crate"),
    ("cortex_m_rt", "the firmware's runtime crate"),
    (
        "rand",
        "named where the docs say why its distributions are not used",
    ),
    ("rand_core", "the RNG traits"),
    ("rand_xorshift", "the random streams' generator crate"),
    (
        "XorShiftRng",
        "rand_xorshift's generator (its seed_from_u64 is rand_core's)",
    ),
    ("SeedableRng", "rand_core's seeding trait"),
    ("RngCore", "rand_core's generator trait"),
    (
        "SliceRandom",
        "rand's shuffling trait, named where the docs say why it is not used",
    ),
    ("TryFrom", "the standard conversion trait"),
    ("NorFlash", "embedded_storage's flash trait"),
    ("ReadNorFlash", "embedded_storage's flash trait"),
    (
        "CobsDecoder",
        "the cobs crate's decoder, the crate not taken",
    ),
    ("libm", "the software maths library"),
    ("micromath", "the fast-math feature's approximations"),
    ("tiny_http", "the web pendant's HTTP server crate"),
    ("serde", "serialisation traits"),
    ("serde_json", "JSON of the host's outputs"),
    ("clap", "the command-line parser"),
    ("rayon", "the experiments' thread pool"),
    ("plotters", "the SVG plots"),
    ("anyhow", "the host's error type"),
    ("thiserror", "error derives"),
    ("hmac", "HMAC of the authenticated frames"),
    ("sha2", "SHA-256 of the authenticated frames"),
    ("zeroize", "key erasure"),
    ("base16ct", "constant-time hex of the pairing key"),
    ("crc", "the frames' CRC-32"),
    ("libc", "the host binary's SIGPIPE call"),
    ("proptest", "property tests"),
    ("libfuzzer_sys", "the fuzz target's harness"),
    (
        "gen_range",
        "rand's method, named where the docs say why it is not used",
    ),
    ("seed_from_u64", "rand_core's SeedableRng method"),
    ("next_u32", "rand_core's RngCore method"),
    ("next_u64", "rand_core's RngCore method"),
    ("to_bits", "the standard float method"),
    ("from_bits", "the standard float method"),
    ("chunked_transfer", "tiny_http's chunked encoder"),
    ("no_std", "the crate attribute"),
    ("x86_64", "the target architecture"),
    // The maths' notation, not code.
    ("e_colour", "model.md's one-hot feature vector"),
    ("a_f", "model.md's instructed action"),
];

/// Files the docs name that are not in the repository, and why; an entry ending in `/` covers
/// everything under it.
const NOT_IN_REPO: &[(&str, &str)] = &[
    ("big.txt", "a world file the README's example writes"),
    ("curve.png", "the plot the README's Python example writes"),
    ("my-world.txt", "a user's world file"),
    ("my-sweep.toml", "a user's sweep file"),
    (
        "panel-noise.svg",
        "what the example sweep of docs/sweeps.md writes",
    ),
    ("results/", "what runs write"),
    ("shards/", "what sharded runs write"),
    ("target/", "what cargo builds"),
    (
        "multimodal_feedback.py",
        "the reference's file (model.md), not tutelage's",
    ),
];

/// Extensions that make a token a file path.
const EXTENSIONS: &[&str] = &[
    "rs", "md", "py", "toml", "sbatch", "sh", "txt", "svg", "png", "x",
];

/// Top-level folders: a token starting with one of them is a path.
const ROOTS: &[&str] = &[
    "core",
    "host-sim",
    "tests",
    "firmware-example",
    "fuzz",
    "docs",
    "scripts",
    ".ci",
];

/// One name in a doc that the workspace does not have.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Stale {
    doc: String,
    line: usize,
    reference: String,
    why: String,
}

impl fmt::Display for Stale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}: `{}`: {}",
            self.doc, self.line, self.reference, self.why
        )
    }
}

/// What one `.rs` file defines, exports and implements.
#[derive(Default)]
struct SourceFacts {
    path: String,
    /// Items: fn, struct, enum, trait, type, const, static, mod, macro.
    items: HashSet<String>,
    /// Items plus enum variants and struct fields: what may follow `Type::`.
    members: HashSet<String>,
    /// Every identifier of the file's `pub use` / `pub(crate) use` statements.
    exports: HashSet<String>,
    /// Every identifier between `impl` and its `{`, and every type the file defines.
    implements: HashSet<String>,
    /// Names of the `mod` declarations in the file.
    submodules: HashSet<String>,
}

/// The workspace as the checker sees it.
struct Workspace {
    /// Every file, relative to the repository root, with `/` separators.
    files: HashSet<String>,
    /// Every folder, relative to the repository root, without a trailing `/`.
    dirs: HashSet<String>,
    sources: Vec<SourceFacts>,
    /// Module name -> the sources that are (or contain) that module.
    modules: HashMap<String, Vec<usize>>,
    /// Names defined as struct, enum, trait, type or union anywhere.
    types: HashSet<String>,
    /// Everything any source defines (items and members).
    defined: HashSet<String>,
}

impl Workspace {
    /// The workspace from its files: `(path, contents)` for every `.rs` file, and every path.
    fn new(rust: &[(String, String)], all_files: impl IntoIterator<Item = String>) -> Self {
        let files: HashSet<String> = all_files.into_iter().collect();
        let mut dirs = HashSet::new();
        for f in &files {
            let mut p = f.as_str();
            while let Some(i) = p.rfind('/') {
                p = &p[..i];
                dirs.insert(p.to_owned());
            }
        }
        let mut sources = Vec::new();
        let mut modules: HashMap<String, Vec<usize>> = HashMap::new();
        let mut types = HashSet::new();
        let mut defined = HashSet::new();
        for (path, text) in rust {
            let (facts, inline_mods, type_names) = scan_rust(path, text);
            let index = sources.len();
            if let Some(name) = module_name(path) {
                modules.entry(name).or_default().push(index);
            }
            for m in inline_mods {
                modules.entry(m).or_default().push(index);
            }
            types.extend(type_names);
            defined.extend(facts.members.iter().cloned());
            sources.push(facts);
        }
        Workspace {
            files,
            dirs,
            sources,
            modules,
            types,
            defined,
        }
    }

    /// The workspace this test runs in.
    fn load(root: &Path) -> Self {
        let mut all = Vec::new();
        walk(root, root, &mut all);
        let rust: Vec<(String, String)> = all
            .iter()
            .filter(|p| p.ends_with(".rs"))
            .filter_map(|p| Some((p.clone(), std::fs::read_to_string(root.join(p)).ok()?)))
            .collect();
        Workspace::new(&rust, all)
    }

    fn sources_defining_type(&self, ty: &str) -> Vec<usize> {
        (0..self.sources.len())
            .filter(|&i| self.sources[i].implements.contains(ty))
            .collect()
    }

    /// The sources that are submodule `name` of the module made of `parents`.
    fn submodule(&self, parents: &[usize], name: &str) -> Vec<usize> {
        let mut out = Vec::new();
        for &p in parents {
            let parent = &self.sources[p];
            if !parent.submodules.contains(name) {
                continue;
            }
            let dir = module_dir(&parent.path);
            let candidates = [format!("{dir}/{name}.rs"), format!("{dir}/{name}/mod.rs")];
            let mut found = false;
            for (i, s) in self.sources.iter().enumerate() {
                if candidates.contains(&s.path) {
                    out.push(i);
                    found = true;
                }
            }
            if !found {
                // An inline `mod name { ... }`: the parent file holds it.
                out.push(p);
            }
        }
        out
    }

    /// Why the Rust path `segments` does not resolve, if it does not.
    fn check_path(&self, segments: &[String]) -> Option<String> {
        enum Scope {
            Module(String, Vec<usize>),
            Type(String),
            Item,
        }
        let first = segments[0].as_str();
        if EXTERNAL.iter().any(|(name, _)| *name == first) || first == "crate" {
            return None;
        }
        let mut scope = match first {
            "tutelage_core" => Scope::Module(first.into(), self.crate_root("core/src/lib.rs")),
            "host_sim" => Scope::Module(first.into(), self.crate_root("host-sim/src/lib.rs")),
            _ => match self.modules.get(first) {
                Some(files) => Scope::Module(first.into(), files.clone()),
                None if self.types.contains(first) => Scope::Type(first.into()),
                None => return Some(format!("no module or type `{first}` in the workspace")),
            },
        };
        for seg in &segments[1..] {
            let seg = seg.as_str();
            scope = match scope {
                Scope::Module(name, files) => {
                    let sub = self.submodule(&files, seg);
                    if !sub.is_empty() {
                        Scope::Module(seg.into(), sub)
                    } else if files.iter().any(|&i| {
                        self.sources[i].items.contains(seg) || self.sources[i].exports.contains(seg)
                    }) {
                        if self.types.contains(seg) {
                            Scope::Type(seg.into())
                        } else {
                            Scope::Item
                        }
                    } else {
                        return Some(format!("module `{name}` has no item `{seg}`"));
                    }
                }
                Scope::Type(ty) => {
                    let files = self.sources_defining_type(&ty);
                    if files.iter().any(|&i| self.sources[i].members.contains(seg)) {
                        Scope::Item
                    } else {
                        return Some(format!("type `{ty}` has no member `{seg}`"));
                    }
                }
                Scope::Item => return None,
            };
        }
        None
    }

    fn crate_root(&self, lib: &str) -> Vec<usize> {
        (0..self.sources.len())
            .filter(|&i| self.sources[i].path == lib)
            .collect()
    }

    /// Why the file path `token` (as written in `doc`) does not exist, if it does not.
    fn check_file(&self, doc: &str, token: &str) -> Option<String> {
        let dir_only = token.ends_with('/');
        let path = token.trim_end_matches('/');
        let exists = |p: &str| {
            if dir_only {
                self.dirs.contains(p)
            } else {
                self.files.contains(p) || self.dirs.contains(p)
            }
        };
        let doc_dir = doc.rfind('/').map_or("", |i| &doc[..i]);
        let relative = normalise(&format!("{doc_dir}/{path}"));
        if exists(path) || relative.as_deref().is_some_and(exists) {
            return None;
        }
        let rooted = ROOTS.iter().any(|r| path.split('/').next() == Some(r));
        if !rooted {
            let suffix = format!("/{path}");
            let pool: Box<dyn Iterator<Item = &String>> = if dir_only {
                Box::new(self.dirs.iter())
            } else {
                Box::new(self.files.iter().chain(self.dirs.iter()))
            };
            let found = pool.into_iter().any(|f| f.ends_with(&suffix) || f == path);
            if found {
                return None;
            }
        }
        Some(if rooted {
            "no such file or folder from the repository root or the doc's folder".into()
        } else {
            "no file or folder of the workspace ends with this path".into()
        })
    }

    /// Every stale reference of the Markdown text `text` of the file `doc` (relative to the
    /// root).
    fn check_doc(
        &self,
        doc: &str,
        text: &str,
        headings: &HashMap<String, Vec<String>>,
    ) -> Vec<Stale> {
        let mut out = Vec::new();
        let mut fenced = false;
        for (n, line) in text.lines().enumerate() {
            let mut flag = |reference: &str, why: String| {
                // A link's target is also a path token: one entry per name and line.
                if out
                    .iter()
                    .any(|s: &Stale| s.line == n + 1 && s.reference == reference)
                {
                    return;
                }
                out.push(Stale {
                    doc: doc.into(),
                    line: n + 1,
                    reference: reference.into(),
                    why,
                })
            };
            if line.trim_start().starts_with("```") {
                fenced = !fenced;
                continue;
            }
            for (written, segments) in rust_paths(line) {
                if let Some(why) = self.check_path(&segments) {
                    flag(&written, why);
                }
            }
            for token in path_tokens(line) {
                if let Some(why) = self.check_file(doc, &token) {
                    flag(&token, why);
                }
            }
            if fenced {
                continue;
            }
            for name in backticked_snake_names(line) {
                if !self.defined.contains(&name) && !EXTERNAL.iter().any(|(e, _)| *e == name) {
                    flag(&name, "defined nowhere in the workspace".into());
                }
            }
            // "`host-sim/tests/pendant.rs` `a_faulty_link_changes_nothing`": a name after a
            // source file on the same line is that file's.
            let mut file: Option<&SourceFacts> = None;
            for span in backticked(line) {
                if let Some(f) = self.sources.iter().find(|f| f.path == span) {
                    file = Some(f);
                    continue;
                }
                let names = backticked_snake_names(&format!("`{span}`"));
                let (Some(f), [name]) = (file, names.as_slice()) else {
                    continue;
                };
                if self.defined.contains(name) && !f.members.contains(name) {
                    flag(name, format!("defined, but not in {}", f.path));
                }
            }
            for name in backticked_type_names(line) {
                if !self.defined.contains(&name) && !EXTERNAL.iter().any(|(e, _)| *e == name) {
                    flag(&name, "defined nowhere in the workspace".into());
                }
            }
            for target in link_targets(line) {
                let (file, anchor) = match target.split_once('#') {
                    Some((f, a)) => (f, Some(a)),
                    None => (target.as_str(), None),
                };
                let doc_dir = doc.rfind('/').map_or("", |i| &doc[..i]);
                let resolved = if file.is_empty() {
                    Some(doc.to_owned())
                } else {
                    normalise(&format!("{doc_dir}/{file}"))
                };
                let Some(resolved) = resolved.filter(|r| {
                    self.files.contains(r) || self.dirs.contains(r.trim_end_matches('/'))
                }) else {
                    flag(&target, "the link's target does not exist".into());
                    continue;
                };
                if let Some(anchor) = anchor {
                    match headings.get(&resolved) {
                        Some(slugs) if slugs.iter().any(|s| s == anchor) => {}
                        Some(_) => flag(&target, format!("{resolved} has no heading #{anchor}")),
                        None => flag(
                            &target,
                            format!("{resolved} is not a checked Markdown file"),
                        ),
                    }
                }
            }
        }
        out
    }
}

/// The GitHub anchors of the headings of a Markdown text.
fn heading_slugs(text: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        let Some(title) = line.strip_prefix('#') else {
            continue;
        };
        if fenced {
            continue;
        }
        let title = title.trim_start_matches('#').trim();
        let base: String = title
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let mut slug = base.clone();
        let mut k = 1;
        while out.contains(&slug) {
            slug = format!("{base}-{k}");
            k += 1;
        }
        out.push(slug);
    }
    out
}

/// `a/./b/../c` -> `a/c`; `None` if it climbs above the root.
fn normalise(path: &str) -> Option<String> {
    let mut parts: Vec<&str> = Vec::new();
    for p in path.split('/') {
        match p {
            "" | "." => {}
            ".." => {
                parts.pop()?;
            }
            p => parts.push(p),
        }
    }
    Some(parts.join("/"))
}

/// The module a file is: its stem, or its folder for `mod.rs`; `None` for crate roots.
fn module_name(path: &str) -> Option<String> {
    let file = path.rsplit('/').next()?;
    let stem = file.strip_suffix(".rs")?;
    match stem {
        "lib" | "main" => None,
        "mod" => path.rsplit('/').nth(1).map(str::to_owned),
        s => Some(s.to_owned()),
    }
}

/// The folder holding a module file's submodules.
fn module_dir(path: &str) -> String {
    let (dir, file) = path.rsplit_once('/').unwrap_or(("", path));
    match file {
        "mod.rs" | "lib.rs" | "main.rs" => dir.to_owned(),
        f => format!("{dir}/{}", f.trim_end_matches(".rs")),
    }
}

/// Every file under `dir`, relative to `root`, but build outputs and VCS data.
fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path: PathBuf = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            if matches!(name.as_str(), "target" | ".git" | "results" | "artifacts") {
                continue;
            }
            walk(root, &path, out);
        } else if let Ok(rel) = path.strip_prefix(root) {
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
    }
}

/// A token of Rust source.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Tok {
    Ident(String),
    Punct(char),
}

/// Rust source as identifiers and punctuation; comments, string and char literals, numbers and
/// attributes dropped.
fn tokenise(text: &str) -> Vec<Tok> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let at = |i: usize| chars.get(i).copied().unwrap_or('\0');
    while i < chars.len() {
        let c = chars[i];
        if c == '/' && at(i + 1) == '/' {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < chars.len() {
                if chars[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if chars[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if (c == 'r' || c == 'b')
            && (at(i + 1) == '"' || at(i + 1) == '#' || (at(i + 1) == 'r' && c == 'b'))
            && raw_string_end(&chars, i).is_some()
        {
            i = raw_string_end(&chars, i).unwrap_or(chars.len());
        } else if c == '"' || (c == 'b' && at(i + 1) == '"') {
            i += if c == 'b' { 2 } else { 1 };
            while i < chars.len() && chars[i] != '"' {
                i += if chars[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
        } else if c == '\'' {
            // A char literal ('a', '\n', '\u{1F}') or a lifetime ('a).
            if at(i + 1) == '\\' {
                i += 3;
                while i < chars.len() && chars[i] != '\'' {
                    i += 1;
                }
                i += 1;
            } else if at(i + 2) == '\'' {
                i += 3;
            } else {
                i += 1;
                while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
            }
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push(Tok::Ident(chars[start..i].iter().collect()));
        } else if c.is_ascii_digit() {
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
        } else if c == '#' && (at(i + 1) == '[' || (at(i + 1) == '!' && at(i + 2) == '[')) {
            // An attribute: skip to its matching `]`.
            while chars[i] != '[' {
                i += 1;
            }
            let mut depth = 0;
            while i < chars.len() {
                match chars[i] {
                    '[' => depth += 1,
                    ']' => depth -= 1,
                    '"' => {
                        i += 1;
                        while i < chars.len() && chars[i] != '"' {
                            i += if chars[i] == '\\' { 2 } else { 1 };
                        }
                    }
                    _ => {}
                }
                i += 1;
                if depth == 0 {
                    break;
                }
            }
        } else {
            if !c.is_whitespace() {
                out.push(Tok::Punct(c));
            }
            i += 1;
        }
    }
    out
}

/// The end of a raw string literal (`r"..."`, `r#"..."#`, `br"..."`) starting at `i`.
fn raw_string_end(chars: &[char], mut i: usize) -> Option<usize> {
    if chars.get(i) == Some(&'b') {
        i += 1;
    }
    if chars.get(i) != Some(&'r') {
        return None;
    }
    i += 1;
    let mut hashes = 0;
    while chars.get(i) == Some(&'#') {
        hashes += 1;
        i += 1;
    }
    if chars.get(i) != Some(&'"') {
        return None;
    }
    i += 1;
    while i < chars.len() {
        if chars[i] == '"' && (0..hashes).all(|k| chars.get(i + 1 + k) == Some(&'#')) {
            return Some(i + 1 + hashes);
        }
        i += 1;
    }
    Some(chars.len())
}

/// What a Rust file defines: its facts, its inline modules and the types it defines.
fn scan_rust(path: &str, text: &str) -> (SourceFacts, Vec<String>, Vec<String>) {
    let toks = tokenise(text);
    let mut facts = SourceFacts {
        path: path.to_owned(),
        ..SourceFacts::default()
    };
    let mut inline_mods = Vec::new();
    let mut type_names = Vec::new();
    let ident = |i: usize| match toks.get(i) {
        Some(Tok::Ident(s)) => Some(s.as_str()),
        _ => None,
    };
    let punct = |i: usize, c: char| toks.get(i) == Some(&Tok::Punct(c));
    for i in 0..toks.len() {
        let Some(word) = ident(i) else { continue };
        match word {
            "fn" | "struct" | "enum" | "trait" | "type" | "const" | "static" | "mod" | "union" => {
                let mut j = i + 1;
                if ident(j) == Some("mut") {
                    j += 1;
                }
                let Some(name) = ident(j) else { continue };
                if matches!(name, "fn" | "unsafe" | "extern" | "async") {
                    continue;
                }
                facts.items.insert(name.to_owned());
                facts.members.insert(name.to_owned());
                match word {
                    "fn" => parameters(&toks, j, &mut facts.members),
                    "mod" => {
                        facts.submodules.insert(name.to_owned());
                        if punct(j + 1, '{') {
                            inline_mods.push(name.to_owned());
                        }
                    }
                    "struct" | "enum" | "trait" | "type" | "union" => {
                        type_names.push(name.to_owned());
                        facts.implements.insert(name.to_owned());
                        if word == "type" {
                            // An alias: its members are those of the types it names.
                            let mut k = j + 1;
                            while k < toks.len() && !punct(k, ';') && !punct(k, '{') {
                                if let Some(t) = ident(k) {
                                    facts.implements.insert(t.to_owned());
                                }
                                k += 1;
                            }
                        }
                        if word == "enum" || word == "struct" {
                            body_members(&toks, j + 1, word == "enum", &mut facts.members);
                        }
                    }
                    _ => {}
                }
            }
            "macro_rules" if punct(i + 1, '!') => {
                if let Some(name) = ident(i + 2) {
                    facts.items.insert(name.to_owned());
                    facts.members.insert(name.to_owned());
                }
            }
            "impl" => {
                let mut k = i + 1;
                while k < toks.len() && !punct(k, '{') && !punct(k, ';') {
                    if let Some(t) = ident(k) {
                        facts.implements.insert(t.to_owned());
                    }
                    k += 1;
                }
            }
            "use" => {
                let public = ident(i.wrapping_sub(1)) == Some("pub")
                    || (punct(i.wrapping_sub(1), ')') && i >= 4 && ident(i - 4) == Some("pub"));
                if !public {
                    continue;
                }
                let mut k = i + 1;
                while k < toks.len() && !punct(k, ';') {
                    if let Some(t) = ident(k) {
                        facts.exports.insert(t.to_owned());
                    }
                    k += 1;
                }
            }
            _ => {}
        }
    }
    (facts, inline_mods, type_names)
}

/// The variants (enum) or named fields (struct) of the body after the tokens at `from`.
fn body_members(toks: &[Tok], from: usize, is_enum: bool, members: &mut HashSet<String>) {
    let mut k = from;
    // Skip generics and where clauses to the body; a `;` or `(` first means no named body.
    while k < toks.len() {
        match &toks[k] {
            Tok::Punct('{') => break,
            Tok::Punct(';') => return,
            Tok::Punct('(') if !is_enum => return,
            _ => k += 1,
        }
    }
    let mut open: Vec<char> = Vec::new();
    let mut prev: Option<&Tok> = None;
    while k < toks.len() {
        let t = &toks[k];
        match t {
            Tok::Punct(c @ ('{' | '(' | '[' | '<')) => open.push(*c),
            Tok::Punct('}' | ')' | ']') => {
                open.pop();
                if open.is_empty() {
                    return;
                }
            }
            // `->` inside a field type closes nothing.
            Tok::Punct('>') if prev != Some(&Tok::Punct('-')) => {
                open.pop();
            }
            Tok::Ident(name) => {
                let after_sep = matches!(prev, Some(Tok::Punct('{')) | Some(Tok::Punct(',')));
                let after_vis = matches!(prev, Some(Tok::Ident(p)) if p == "pub")
                    || matches!(prev, Some(Tok::Punct(')')));
                let next_colon = toks.get(k + 1) == Some(&Tok::Punct(':'))
                    && toks.get(k + 2) != Some(&Tok::Punct(':'));
                let field = (after_sep || after_vis) && next_colon;
                let named = match (is_enum, open.as_slice()) {
                    // A variant, or a field of a struct-like variant.
                    (true, ['{']) => after_sep,
                    (true, ['{', '{']) => field,
                    (false, ['{']) => field,
                    _ => false,
                };
                if named {
                    members.insert(name.clone());
                }
            }
            _ => {}
        }
        prev = Some(t);
        k += 1;
    }
}

/// The parameter names of the function whose name is the token at `name`.
fn parameters(toks: &[Tok], name: usize, members: &mut HashSet<String>) {
    let mut k = name + 1;
    while k < toks.len() && toks[k] != Tok::Punct('(') {
        if matches!(toks[k], Tok::Punct('{' | ';')) {
            return;
        }
        k += 1;
    }
    let mut depth = 0usize;
    while k < toks.len() {
        match &toks[k] {
            Tok::Punct('(' | '[' | '{') => depth += 1,
            Tok::Punct(')' | ']' | '}') => {
                depth -= 1;
                if depth == 0 {
                    return;
                }
            }
            Tok::Ident(p) if depth == 1 => {
                let before = k.checked_sub(1).map(|i| &toks[i]);
                let after_sep = matches!(before, Some(Tok::Punct('(' | ',')))
                    || matches!(before, Some(Tok::Ident(m)) if m == "mut");
                let next_colon = toks.get(k + 1) == Some(&Tok::Punct(':'))
                    && toks.get(k + 2) != Some(&Tok::Punct(':'));
                if after_sep && next_colon {
                    members.insert(p.clone());
                }
            }
            _ => {}
        }
        k += 1;
    }
}

fn is_ident_start(c: char) -> bool {
    c.is_ascii_alphabetic() || c == '_'
}

fn is_ident_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The Rust paths of two or more segments in a line: `(as written, segments)`, with generics
/// and turbofish dropped and `a::{b, c}` expanded.
fn rust_paths(line: &str) -> Vec<(String, Vec<String>)> {
    let chars: Vec<char> = line.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let starts = is_ident_start(chars[i])
            && (i == 0 || !(is_ident_char(chars[i - 1]) || chars[i - 1] == ':'));
        if !starts {
            i += 1;
            continue;
        }
        let start = i;
        let mut paths = Vec::new();
        let end = parse_path(&chars, i, Vec::new(), &mut paths);
        let written: String = chars[start..end].iter().collect();
        for p in paths {
            if p.len() >= 2 {
                out.push((written.clone(), p));
            }
        }
        i = end.max(i + 1);
    }
    out
}

/// Parses a path (with groups) at `i`, after the segments `prefix`; pushes every complete path
/// onto `out` and returns where it ends.
fn parse_path(
    chars: &[char],
    mut i: usize,
    mut prefix: Vec<String>,
    out: &mut Vec<Vec<String>>,
) -> usize {
    loop {
        let start = i;
        while i < chars.len() && is_ident_char(chars[i]) {
            i += 1;
        }
        if i == start {
            out.push(prefix);
            return i;
        }
        prefix.push(chars[start..i].iter().collect());
        i = skip_generics(chars, i);
        if !(chars.get(i) == Some(&':') && chars.get(i + 1) == Some(&':')) {
            out.push(prefix);
            return i;
        }
        let after = i + 2;
        match chars.get(after) {
            Some('<') => {
                // A turbofish: the path ends with it.
                out.push(prefix);
                return skip_generics(chars, after);
            }
            Some('{') => {
                let mut j = after + 1;
                loop {
                    while chars.get(j) == Some(&' ') {
                        j += 1;
                    }
                    match chars.get(j) {
                        Some(c) if is_ident_start(*c) => {
                            j = parse_path(chars, j, prefix.clone(), out);
                        }
                        _ => return j,
                    }
                    while chars.get(j) == Some(&' ') {
                        j += 1;
                    }
                    match chars.get(j) {
                        Some(',') => j += 1,
                        Some('}') => return j + 1,
                        _ => return j,
                    }
                }
            }
            Some(c) if is_ident_start(*c) => i = after,
            _ => {
                out.push(prefix);
                return i;
            }
        }
    }
}

/// Past a balanced `<...>` at `i`, if there is one.
fn skip_generics(chars: &[char], i: usize) -> usize {
    if chars.get(i) != Some(&'<') {
        return i;
    }
    let mut depth = 0;
    let mut j = i;
    while j < chars.len() {
        match chars[j] {
            '<' => depth += 1,
            '>' => {
                depth -= 1;
                if depth == 0 {
                    return j + 1;
                }
            }
            c if !(is_ident_char(c) || matches!(c, ' ' | ',' | ':' | '&' | '\'')) => return i,
            _ => {}
        }
        j += 1;
    }
    i
}

/// The spans between backticks of a line (outside code fences).
fn backticked(line: &str) -> Vec<&str> {
    line.split('`').skip(1).step_by(2).collect()
}

/// Backticked spans that are a type name: `CamelCase` with two or more capitals, or a
/// capitalised name with generics (`Grid<N>`).
fn backticked_type_names(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for span in backticked(line) {
        let (name, generics) = match span.split_once('<') {
            Some((n, g)) if g.ends_with('>') => (n, true),
            Some(_) => continue,
            None => (span, false),
        };
        let mut chars = name.chars();
        let Some(first) = chars.next() else { continue };
        if !first.is_ascii_uppercase() || !name.chars().all(is_ident_char) {
            continue;
        }
        let capitals = name.chars().filter(char::is_ascii_uppercase).count();
        let lower = name.chars().any(|c| c.is_ascii_lowercase());
        if lower && (capitals >= 2 || generics) && !name.contains('_') {
            out.push(name.to_owned());
        }
    }
    out
}

/// Backticked spans that are a `snake_case` name with an underscore (a function, a test, a
/// field), optionally called (`solve_with_gradients(w)`).
fn backticked_snake_names(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for span in backticked(line) {
        let name = match span.split_once('(') {
            Some((n, args)) if args.ends_with(')') => n,
            Some(_) => continue,
            None => span,
        };
        let shaped = name.starts_with(|c: char| c.is_ascii_lowercase())
            && name.contains('_')
            && !name.ends_with('_')
            && name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if shaped {
            out.push(name.to_owned());
        }
    }
    out
}

/// Tokens of a line that name a file or folder of the workspace.
fn path_tokens(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let separators =
        |c: char| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-' | '/' | '*'));
    for raw in line.split(separators) {
        let token = raw.trim_end_matches(['.', ',']);
        if token.is_empty() || token.starts_with('/') || token.contains('*') || token.contains("//")
        {
            continue;
        }
        let token = token.strip_prefix("./").unwrap_or(token);
        let explicit_local = raw.starts_with("./");
        let first = token.split('/').next().unwrap_or("");
        let rooted = token.contains('/') && ROOTS.contains(&first);
        let last = token.trim_end_matches('/').rsplit('/').next().unwrap_or("");
        let has_ext = match last.rsplit_once('.') {
            Some((stem, ext)) => {
                !stem.is_empty()
                    && stem.chars().any(|c| c.is_ascii_alphabetic())
                    && EXTENSIONS.contains(&ext)
            }
            None => false,
        };
        if !(rooted || has_ext || explicit_local) {
            continue;
        }
        let outside = NOT_IN_REPO
            .iter()
            .any(|(name, _)| token == *name || (name.ends_with('/') && token.starts_with(name)));
        if outside {
            continue;
        }
        out.push(token.to_owned());
    }
    out
}

/// Targets of the Markdown links `[text](target)` of a line, but web addresses.
fn link_targets(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let Some(end) = rest.find(')') else { break };
        let target = &rest[..end];
        if !(target.contains("://") || target.starts_with("mailto:") || target.contains(' ')) {
            out.push(target.to_owned());
        }
        rest = &rest[end..];
    }
    out
}

/// The Markdown files whose names are checked: README.md and docs/**/*.md.
fn checked_docs(ws: &Workspace) -> Vec<String> {
    let mut docs: Vec<String> = ws
        .files
        .iter()
        .filter(|f| f.as_str() == "README.md" || (f.starts_with("docs/") && f.ends_with(".md")))
        .cloned()
        .collect();
    docs.sort();
    docs
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn every_name_in_the_docs_exists() {
    let root = repo_root();
    let ws = Workspace::load(&root);
    let docs = checked_docs(&ws);
    assert!(
        docs.len() >= 9,
        "expected README.md and docs/*.md, found {docs:?}"
    );
    // Anchors may point into any Markdown file of the repository.
    let mut headings = HashMap::new();
    let mut texts = Vec::new();
    for f in ws.files.iter().filter(|f| f.ends_with(".md")) {
        let text = std::fs::read_to_string(root.join(f)).expect("a Markdown file");
        headings.insert(f.clone(), heading_slugs(&text));
        if docs.contains(f) {
            texts.push((f.clone(), text));
        }
    }
    texts.sort();
    let stale: Vec<Stale> = texts
        .iter()
        .flat_map(|(doc, text)| ws.check_doc(doc, text, &headings))
        .collect();
    let list: Vec<String> = stale.iter().map(ToString::to_string).collect();
    assert!(
        stale.is_empty(),
        "{} stale reference(s) in the docs (rename the doc's reference, or, for a name outside \
         the workspace, add it to EXTERNAL / NOT_IN_REPO in tests/tests/docs.rs with a reason):\n{}",
        stale.len(),
        list.join("\n")
    );
}

/// A workspace of three small files, for the checker's own tests.
fn fake_workspace() -> Workspace {
    let rust = vec![
        (
            "core/src/lib.rs".to_owned(),
            "//! fn ghost() in a comment defines nothing\npub mod learn;\npub mod random;\n\
             pub use learn::Learner;\npub mod plan { pub fn solve() {} }\n"
                .to_owned(),
        ),
        (
            "core/src/learn.rs".to_owned(),
            "use crate::random::stream_rng;\npub struct Learner<const N: usize> { pub gradient_steps: u16 }\n\
             impl<const N: usize> Learner<N> {\n    pub fn instruct(&mut self) { let s = \"fn fake() {}\"; }\n}\n\
             pub enum Stream { Learner = 1, World(u8), #[doc(hidden)] Other { x_bits: u8 } }\n\
             fn cell_pass(t_prev_hi: &[u8], mut n_x: u8) -> u8 { let local_name = 1; n_x }\n"
                .to_owned(),
        ),
        (
            "core/src/random.rs".to_owned(),
            "pub fn stream_rng() {}\npub(crate) fn below<R: ?Sized>(r: &mut R, n: u32) -> u32 { n }\n"
                .to_owned(),
        ),
    ];
    let mut files: Vec<String> = rust.iter().map(|(p, _)| p.clone()).collect();
    files.push("docs/model.md".into());
    files.push("docs/slurm/README.md".into());
    files.push("run-tests".into());
    Workspace::new(&rust, files)
}

#[test]
fn the_checker_flags_stale_names_and_passes_live_ones() {
    let ws = fake_workspace();
    let doc = "\
# The model
Live: `random::stream_rng`, `random::below(n)`, `learn::Learner::instruct`, `Learner<N>`,
`tutelage_core::Learner::gradient_steps`, `Stream::World`, `Stream::Other`, `plan::solve`,
`learn::{Learner, Stream}`, `std::mem::size_of`, `XorShiftRng::seed_from_u64`,
core/src/learn.rs, `src/`, `src/random.rs`, [the model](#the-model), [slurm](slurm/README.md),
./run-tests and `my-world.txt`.
Stale: `learn::stream_rng` and `Learner::evaluate`
then `cli_basics.rs`, host-sim/tests/gone.rs and `ghost::thing`,
`StaticSession`, [a link](missing.md), [an anchor](model.md#nowhere), `learn::{Learner, Gone}`
and `fake::x`, `tutelage_core::Robot`.
Names: `gradient_steps`, `x_bits`, `t_prev_hi`, `cell_pass(t, n)`, `e_colour`; `learner_for_benchmarks`, `local_name`.
In files: `core/src/random.rs` `stream_rng`, then `gradient_steps`; `core/src/learn.rs` `gradient_steps`.
";
    let mut headings = HashMap::new();
    headings.insert("docs/model.md".to_owned(), heading_slugs(doc));
    let stale = ws.check_doc("docs/model.md", doc, &headings);
    let found: Vec<(usize, &str)> = stale
        .iter()
        .map(|s| (s.line, s.reference.as_str()))
        .collect();
    assert_eq!(
        found,
        [
            (7, "learn::stream_rng"),
            (7, "Learner::evaluate"),
            (8, "ghost::thing"),
            (8, "cli_basics.rs"),
            (8, "host-sim/tests/gone.rs"),
            (9, "learn::{Learner, Gone}"),
            (9, "missing.md"),
            (9, "StaticSession"),
            (9, "model.md#nowhere"),
            (10, "fake::x"),
            (10, "tutelage_core::Robot"),
            (11, "learner_for_benchmarks"),
            (11, "local_name"),
            (12, "gradient_steps"),
        ],
        "{stale:#?}"
    );
    let message = stale[0].to_string();
    assert_eq!(
        message,
        "docs/model.md:7: `learn::stream_rng`: module `learn` has no item `stream_rng`"
    );
}

#[test]
fn comments_and_strings_define_nothing() {
    let ws = fake_workspace();
    assert!(ws.defined.contains("instruct"));
    assert!(ws.defined.contains("gradient_steps"));
    assert!(ws.defined.contains("World"));
    assert!(!ws.defined.contains("ghost"), "a comment's `fn ghost`");
    assert!(!ws.defined.contains("fake"), "a string's `fn fake`");
    assert!(!ws.defined.contains("hidden"), "an attribute's contents");
}

#[test]
fn anchors_are_github_slugs() {
    let slugs = heading_slugs(
        "# The model\n## Differences from the reference\n```\n# no\n```\n### f32, f64 and ties\n## The model\n",
    );
    assert_eq!(
        slugs,
        [
            "the-model",
            "differences-from-the-reference",
            "f32-f64-and-ties",
            "the-model-1"
        ]
    );
}
