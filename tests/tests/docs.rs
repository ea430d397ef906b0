//! The repository stands on its own: every relative Markdown link and image resolves to a
//! tracked file (and its `#anchor` to a heading of it), every citation of a section in the
//! convention `docs/spec.md "Discrete time"` (the page's path from the root, then the
//! heading in double quotes) names a tracked page and one of its headings, and
//! nothing points outside the repository at the math contract's old home. A clone has
//! only what git tracks, so that is what the links must land on.
//!
//! Pure Rust and `git ls-files`: no swarm is started. Every failure is reported at once,
//! one per line, as `file:line: what is wrong`.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root: this crate lives one level below it.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The files git tracks, as `/`-separated paths from the root.
fn tracked(root: &Path) -> BTreeSet<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(root)
        .args(["ls-files", "-z"])
        .output()
        .expect("git runs (the docs test lists the tracked files with git ls-files)");
    assert!(
        out.status.success(),
        "git ls-files failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("tracked paths are UTF-8")
        .split('\0')
        .filter(|p| !p.is_empty())
        .map(str::to_string)
        .collect()
}

/// Whether the checks read this file: not the vendored crates (their own docs), not the
/// changelog (history may name what no longer exists).
fn is_checked(path: &str) -> bool {
    !path.starts_with("vendor/") && path != "CHANGELOG.md"
}

/// Whether citations are looked for in this file: source, scripts, manifests, docs, and
/// extensionless scripts such as `.ci/run`.
fn cites_sections(path: &str) -> bool {
    let name = path.rsplit('/').next().unwrap_or(path);
    match name.rsplit_once('.') {
        Some((stem, ext)) if !stem.is_empty() => {
            matches!(ext, "rs" | "sh" | "toml" | "md" | "py" | "txt")
        }
        _ => true,
    }
}

/// A byte that can be part of a path as the docs write them.
fn is_path_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'/' | b'-')
}

/// 1-based line of byte offset `at`.
fn line_of(text: &str, at: usize) -> usize {
    text.as_bytes()[..at]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// `rel` resolved against the folder `base` (both `/`-separated, from the root); None when
/// it climbs above the root.
fn normalize(base: &str, rel: &str) -> Option<String> {
    let mut parts: Vec<&str> = if rel.starts_with('/') {
        Vec::new()
    } else {
        base.split('/').filter(|p| !p.is_empty()).collect()
    };
    for p in rel.split('/') {
        match p {
            "" | "." => {}
            ".." => {
                parts.pop()?;
            }
            _ => parts.push(p),
        }
    }
    Some(parts.join("/"))
}

/// The folder of a file path (`""` for the root).
fn dir_of(path: &str) -> &str {
    path.rsplit_once('/').map_or("", |(d, _)| d)
}

/// Per line, whether it belongs to a fenced code block (the fence lines included). A
/// fence is three or more backticks or tildes after at most three spaces; it closes at a
/// line of the same character, at least as long, with nothing else on it.
fn fenced_lines(md: &str) -> Vec<bool> {
    let mut open: Option<(u8, usize)> = None;
    md.lines()
        .map(|line| {
            let t = line.trim_start_matches(' ');
            let indent = line.len() - t.len();
            let fence = t
                .as_bytes()
                .first()
                .copied()
                .filter(|&c| c == b'`' || c == b'~');
            let run = fence.map_or(0, |c| t.bytes().take_while(|&b| b == c).count());
            match open {
                Some((c, n)) => {
                    if indent <= 3 && fence == Some(c) && run >= n && t[run..].trim().is_empty() {
                        open = None;
                    }
                    true
                }
                None if indent <= 3 && run >= 3 => {
                    open = Some((fence.unwrap(), run));
                    true
                }
                None => false,
            }
        })
        .collect()
}

/// The ATX headings (`#` to `######`) of a Markdown text outside fenced code, as written:
/// trimmed, without a closing run of `#`. With their 1-based lines.
fn headings(md: &str) -> Vec<(usize, String)> {
    let fenced = fenced_lines(md);
    md.lines()
        .enumerate()
        .filter(|(k, _)| !fenced[*k])
        .filter_map(|(k, line)| {
            let t = line.trim_start_matches(' ');
            if line.len() - t.len() > 3 {
                return None;
            }
            let hashes = t.bytes().take_while(|&b| b == b'#').count();
            let rest = &t[hashes..];
            if !(1..=6).contains(&hashes) || !(rest.is_empty() || rest.starts_with([' ', '\t'])) {
                return None;
            }
            let mut text = rest.trim();
            let closing = text.trim_end_matches('#');
            if closing.is_empty() || closing.ends_with([' ', '\t']) {
                text = closing.trim_end();
            }
            Some((k + 1, text.to_string()))
        })
        .collect()
}

/// GitHub's anchor of a heading: lowercase, every character that is not a letter, a
/// digit, a space, `-` or `_` dropped, spaces to `-`. Inline code and emphasis marks are
/// punctuation, so they go too.
fn slug(heading: &str) -> String {
    heading
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_'))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a Markdown text: each heading's [`slug`], a repeated one suffixed `-1`,
/// `-2`, ... in order, as GitHub does.
fn anchors(md: &str) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    headings(md)
        .into_iter()
        .map(|(_, h)| {
            let s = slug(&h);
            let n = seen.entry(s.clone()).or_insert(0);
            let out = if *n == 0 { s } else { format!("{s}-{n}") };
            *n += 1;
            out
        })
        .collect()
}

/// The line with its inline code spans blanked out (same length), so that what reads as
/// a link inside backticks is not taken for one. A run of backticks without its closing
/// run is left as it is.
fn blank_inline_code(line: &str) -> String {
    let b = line.as_bytes();
    let mut out = b.to_vec();
    let mut i = 0;
    while i < b.len() {
        if b[i] != b'`' {
            i += 1;
            continue;
        }
        let n = b[i..].iter().take_while(|&&c| c == b'`').count();
        let mut j = i + n;
        let mut close = None;
        while j < b.len() {
            if b[j] == b'`' {
                let m = b[j..].iter().take_while(|&&c| c == b'`').count();
                if m == n {
                    close = Some(j);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(c) => {
                out[i..c + n].fill(b' ');
                i = c + n;
            }
            None => i += n,
        }
    }
    // only ASCII bytes were replaced, by ASCII: still UTF-8
    String::from_utf8(out).expect("blanking ASCII keeps UTF-8")
}

/// The link and image targets of a Markdown text outside fenced code and inline code,
/// with their lines: `[text](target "title")`, `![alt](<target>)`, reference
/// definitions `[label]: target`, and `src="..."` / `href="..."` of inline HTML.
fn md_links(md: &str) -> Vec<(usize, String)> {
    let fenced = fenced_lines(md);
    let mut out = Vec::new();
    for (k, raw) in md.lines().enumerate() {
        if fenced[k] {
            continue;
        }
        let line = blank_inline_code(raw);
        let b = line.as_bytes();
        let mut from = 0;
        while let Some(p) = line[from..].find("](") {
            let start = from + p + 2;
            from = start;
            let target = if b.get(start) == Some(&b'<') {
                line[start + 1..]
                    .split('>')
                    .next()
                    .unwrap_or("")
                    .to_string()
            } else {
                let mut depth = 0usize;
                let mut end = start;
                while end < b.len() {
                    match b[end] {
                        b'(' => depth += 1,
                        b')' if depth == 0 => break,
                        b')' => depth -= 1,
                        b' ' | b'\t' => break,
                        _ => {}
                    }
                    end += 1;
                }
                line[start..end].to_string()
            };
            if !target.is_empty() {
                out.push((k + 1, target));
            }
        }
        let t = line.trim_start();
        if line.len() - t.len() <= 3 && t.starts_with('[') && !t.starts_with("[^") {
            if let Some((label, rest)) = t[1..].split_once("]:") {
                if !label.is_empty() && !label.contains(']') {
                    if let Some(target) = rest.split_whitespace().next() {
                        let target = target.trim_start_matches('<').trim_end_matches('>');
                        out.push((k + 1, target.to_string()));
                    }
                }
            }
        }
        for attr in ["src=\"", "href=\""] {
            let mut from = 0;
            while let Some(p) = line[from..].find(attr) {
                let start = from + p + attr.len();
                from = start;
                if let Some(len) = line[start..].find('"') {
                    out.push((k + 1, line[start..start + len].to_string()));
                }
            }
        }
    }
    out
}

/// A citation such as `docs/spec.md "Discrete time"` (or with a comma after the path).
#[derive(Debug, Clone, PartialEq)]
struct Citation {
    line: usize,
    path: String,
    heading: String,
}

/// After a line break inside a citation: the next line's indentation and comment marker
/// (`//!`, `///`, `//`, `#`, `*`, `--`, `>`) and the spaces after it. Returns the offset
/// of what follows.
fn skip_continuation(b: &[u8], mut j: usize) -> usize {
    while j < b.len() && (b[j] == b' ' || b[j] == b'\t') {
        j += 1;
    }
    for marker in [&b"//!"[..], b"///", b"//", b"#", b"*", b"--", b">"] {
        if b[j..].starts_with(marker) {
            j += marker.len();
            break;
        }
    }
    while j < b.len() && (b[j] == b' ' || b[j] == b'\t') {
        j += 1;
    }
    j
}

/// Every citation of the convention in `text`: a path ending in `.md`, an optional comma,
/// white space, then a heading in double quotes (`\"` in a string literal counts as a
/// quote). A citation may wrap onto the next line of a comment (or of a paragraph) once
/// between the path and the heading and once inside the heading; a wrap inside the
/// heading reads as one space.
fn citations(text: &str) -> Vec<Citation> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(p) = text[from..].find(".md") {
        let pos = from + p;
        from = pos + 3;
        let mut s = pos;
        while s > 0 && is_path_byte(b[s - 1]) {
            s -= 1;
        }
        let mut j = pos + 3;
        if s == pos || b.get(j).is_some_and(|&c| c.is_ascii_alphanumeric()) {
            continue;
        }
        if b.get(j) == Some(&b',') {
            j += 1;
        }
        let gap = j;
        while j < b.len() && (b[j] == b' ' || b[j] == b'\t') {
            j += 1;
        }
        if b.get(j) == Some(&b'\n') {
            j = skip_continuation(b, j + 1);
        }
        if j == gap {
            continue;
        }
        if b.get(j) == Some(&b'\\') {
            j += 1;
        }
        if b.get(j) != Some(&b'"') {
            continue;
        }
        j += 1;
        let mut heading = String::new();
        let mut breaks = 0;
        let closed = loop {
            let Some(&c) = b.get(j) else { break false };
            match c {
                b'"' => break true,
                b'\n' => {
                    breaks += 1;
                    if breaks > 1 {
                        break false;
                    }
                    heading.truncate(heading.trim_end().len());
                    heading.push(' ');
                    j = skip_continuation(b, j + 1);
                }
                _ => {
                    let ch = text[j..].chars().next().expect("j is at a char boundary");
                    heading.push(ch);
                    j += ch.len_utf8();
                }
            }
        };
        if heading.ends_with('\\') {
            heading.pop();
        }
        if closed && !heading.trim().is_empty() && heading.len() <= 200 {
            out.push(Citation {
                line: line_of(text, s),
                path: text[s..pos + 3].to_string(),
                heading,
            });
        }
    }
    out
}

/// Mentions of what a clone does not have: the parent folder `shared` the math contract
/// once lived in, and a spec file by any other name than `docs/spec.md` (a relative link
/// from a Markdown file that lands on `docs/spec.md` is that file, and fine).
fn stray_mentions(text: &str, file: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let shared = concat!("..", "/shared");
    let mut from = 0;
    while let Some(p) = text[from..].find(shared) {
        let at = from + p;
        from = at + shared.len();
        out.push((
            line_of(text, at),
            format!("cites {shared}, which a clone of the repository does not have: cite docs/spec.md and a heading of it"),
        ));
    }
    let lower = text.to_ascii_lowercase();
    let b = lower.as_bytes();
    let name = concat!("spec", ".md");
    let mut from = 0;
    while let Some(p) = lower[from..].find(name) {
        let at = from + p;
        from = at + name.len();
        if at > 0 && is_path_byte(b[at - 1]) && b[at - 1] != b'/' {
            continue;
        }
        if b.get(from).is_some_and(|&c| c.is_ascii_alphanumeric()) {
            continue;
        }
        let mut s = at;
        while s > 0 && is_path_byte(b[s - 1]) {
            s -= 1;
        }
        let token = text[s..from].trim_start_matches("./");
        let relative = file.ends_with(".md")
            && normalize(dir_of(file), token).as_deref() == Some("docs/spec.md");
        if token != "docs/spec.md" && !relative {
            out.push((
                line_of(text, s),
                format!(
                    "mentions {:?}: the math contract is docs/spec.md",
                    &text[s..from]
                ),
            ));
        }
    }
    out
}

/// Whether an anchor on a file that is not Markdown is GitHub's line anchor (`L12`,
/// `L12-L20`).
fn is_line_anchor(a: &str) -> bool {
    let one =
        |s: &str| s.len() > 1 && s.starts_with('L') && s[1..].bytes().all(|b| b.is_ascii_digit());
    match a.split_once('-') {
        Some((x, y)) => one(x) && one(y),
        None => one(a),
    }
}

/// What the checks know of the repository.
struct Repo {
    root: PathBuf,
    files: BTreeSet<String>,
    dirs: BTreeSet<String>,
    texts: HashMap<String, Option<String>>,
}

impl Repo {
    fn new(root: PathBuf) -> Self {
        let files = tracked(&root);
        let mut dirs = BTreeSet::new();
        for f in &files {
            let mut d = f.as_str();
            while let Some((parent, _)) = d.rsplit_once('/') {
                dirs.insert(parent.to_string());
                d = parent;
            }
        }
        Self {
            root,
            files,
            dirs,
            texts: HashMap::new(),
        }
    }

    /// The text of a tracked file, None when it is not UTF-8 or not in the work tree.
    fn text(&mut self, path: &str) -> Option<&str> {
        let root = &self.root;
        self.texts
            .entry(path.to_string())
            .or_insert_with(|| std::fs::read_to_string(root.join(path)).ok())
            .as_deref()
    }

    /// Why `path` (from the root) is not something a clone has, or None when it is.
    fn missing(&self, path: &str) -> Option<String> {
        let p = path.trim_end_matches('/');
        if self.files.contains(p) || self.dirs.contains(p) || p.is_empty() {
            None
        } else if self.root.join(p).exists() {
            Some(format!(
                "{p} exists here but git does not track it, so a clone lacks it"
            ))
        } else {
            Some(format!("{p} does not exist"))
        }
    }

    fn check_link(&mut self, file: &str, line: usize, target: &str, fails: &mut Vec<String>) {
        if target.contains("://") || target.starts_with("mailto:") {
            return;
        }
        let (path, anchor) = match target.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (target, None),
        };
        let path = path.replace("%20", " ");
        let resolved = if path.is_empty() {
            file.to_string()
        } else {
            match normalize(dir_of(file), &path) {
                Some(r) => r,
                None => {
                    fails.push(format!(
                        "{file}:{line}: link {target:?} climbs above the repository root"
                    ));
                    return;
                }
            }
        };
        if let Some(why) = self.missing(&resolved) {
            fails.push(format!("{file}:{line}: link {target:?}: {why}"));
            return;
        }
        let Some(anchor) = anchor else { return };
        if resolved.ends_with(".md") {
            let have = self.text(&resolved).map(anchors).unwrap_or_default();
            if !have.iter().any(|a| a == anchor) {
                fails.push(format!(
                    "{file}:{line}: link {target:?}: {resolved} has no heading whose anchor is #{anchor}"
                ));
            }
        } else if !is_line_anchor(anchor) {
            fails.push(format!(
                "{file}:{line}: link {target:?}: #{anchor} on a file that is not Markdown (only line anchors such as #L12 are)"
            ));
        }
    }

    fn check_citation(&mut self, file: &str, c: &Citation, fails: &mut Vec<String>) {
        let path = c.path.trim_start_matches("./");
        if !self.files.contains(path) {
            let why = self.missing(path).unwrap_or_default();
            fails.push(format!(
                "{file}:{}: cites {} \"{}\": {why} (cite a page by its path from the repository root)",
                c.line, c.path, c.heading
            ));
            return;
        }
        let have: Vec<String> = self
            .text(path)
            .map(headings)
            .unwrap_or_default()
            .into_iter()
            .map(|(_, h)| h)
            .collect();
        if !have.contains(&c.heading) {
            fails.push(format!(
                "{file}:{}: cites {path} \"{}\", but {path} has no such heading (it has: {})",
                c.line,
                c.heading,
                have.iter()
                    .map(|h| format!("\"{h}\""))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
}

#[test]
fn every_link_and_cited_heading_exists() {
    let mut repo = Repo::new(root());
    let checked: Vec<String> = repo
        .files
        .iter()
        .filter(|f| is_checked(f))
        .cloned()
        .collect();
    let mut fails = Vec::new();
    let mut seen = (0usize, 0usize);
    for file in &checked {
        let Some(text) = repo.text(file).map(str::to_string) else {
            continue;
        };
        for (line, what) in stray_mentions(&text, file) {
            fails.push(format!("{file}:{line}: {what}"));
        }
        if file.ends_with(".md") {
            for (line, target) in md_links(&text) {
                seen.0 += 1;
                repo.check_link(file, line, &target, &mut fails);
            }
        }
        if cites_sections(file) {
            for c in citations(&text) {
                seen.1 += 1;
                repo.check_citation(file, &c, &mut fails);
            }
        }
    }
    // the checker must have found something to check, or it checks nothing
    assert!(
        seen.0 > 0 && seen.1 > 0,
        "no links ({}) or no citations ({}) found",
        seen.0,
        seen.1
    );
    assert!(
        fails.is_empty(),
        "{} broken link(s) or citation(s):\n{}",
        fails.len(),
        fails.join("\n")
    );
}

#[test]
fn slugs_are_githubs() {
    assert_eq!(slug("Discrete time"), "discrete-time");
    assert_eq!(slug("The paper's cases"), "the-papers-cases");
    assert_eq!(
        slug("The static protocol (undirected followers)"),
        "the-static-protocol-undirected-followers"
    );
    assert_eq!(
        slug("Looking inside a running swarm with `iox2`"),
        "looking-inside-a-running-swarm-with-iox2"
    );
    assert_eq!(
        slug("Watching and keeping a run: Rerun and ROS 2 bags"),
        "watching-and-keeping-a-run-rerun-and-ros-2-bags"
    );
    // '-' and '_' stay, so a spaced dash makes three
    assert_eq!(slug("snake_case - and more"), "snake_case---and-more");
    assert_eq!(slug("Über Größe"), "über-größe");
    // repeated headings get -1, -2
    assert_eq!(
        anchors("# Runs\n## Runs\n## Other\n### Runs\n"),
        vec!["runs", "runs-1", "other", "runs-2"]
    );
}

#[test]
fn headings_skip_code_fences_and_closing_hashes() {
    let md = "# Title #\n```toml\n# not a heading\n```\n~~~~\n```\n## still code\n~~~~\n## Real ##\n#no space\n    # indented code\n####### seven\n";
    let got: Vec<(usize, String)> = headings(md);
    assert_eq!(got, vec![(1, "Title".to_string()), (9, "Real".to_string())]);
    // a closing run of backticks shorter than the opening one does not close
    assert_eq!(
        fenced_lines("````\n```\n# x\n````\n# y"),
        vec![true, true, true, true, false]
    );
}

#[test]
fn links_are_found_outside_code_only() {
    let md =
        "See [the spec](docs/spec.md#discrete-time) and ![fig](docs/figures/a.png \"title\").\n\
              `[not](a-link.md)` and [x](<with space.md>) and [w](https://example.com)\n\
              ```\n[in](code.md)\n```\n\
              [ref]: graphs/paper-static.toml\n\
              <img src=\"docs/figures/b.png\" width=\"400\"> [paren](a_(b).md)\n";
    let got: Vec<(usize, String)> = md_links(md);
    let want: Vec<(usize, String)> = [
        (1, "docs/spec.md#discrete-time"),
        (1, "docs/figures/a.png"),
        (2, "with space.md"),
        (2, "https://example.com"),
        (6, "graphs/paper-static.toml"),
        (7, "a_(b).md"),
        (7, "docs/figures/b.png"),
    ]
    .into_iter()
    .map(|(l, t)| (l, t.to_string()))
    .collect();
    assert_eq!(got, want);
    // `b` and ``d`e`` (a span of two backticks holding one) go; the lone ` stays
    assert_eq!(
        blank_inline_code("a `b` c ``d`e`` f `g"),
        format!("a {} c {} f `g", " ".repeat(3), " ".repeat(7))
    );
}

#[test]
fn citations_are_extracted_in_every_written_form() {
    let c = |text: &str| -> Vec<(usize, String, String)> {
        citations(text)
            .into_iter()
            .map(|c| (c.line, c.path, c.heading))
            .collect()
    };
    let one = |l: usize, p: &str, h: &str| (l, p.to_string(), h.to_string());
    // built from pieces, so that this file's own text holds no citation of a missing page
    let md = concat!(".", "md");
    assert_eq!(
        c(&format!("x\n(docs/faults{md} \"When processes crash\")")),
        vec![one(2, &format!("docs/faults{md}"), "When processes crash")]
    );
    assert_eq!(
        c(&format!("see BENCHMARKS{md}, \"Where the time goes\"")),
        vec![one(1, &format!("BENCHMARKS{md}"), "Where the time goes")]
    );
    // escaped quotes of a string literal
    assert_eq!(
        c(&format!("\"need x (docs/a{md} \\\"A gap\\\") and\"")),
        vec![one(1, &format!("docs/a{md}"), "A gap")]
    );
    // wrapped between the path and the heading, and inside the heading
    assert_eq!(
        c(&format!(
            "//! the laws (docs/a{md}\n//! \"Beyond the paper\")."
        )),
        vec![one(1, &format!("docs/a{md}"), "Beyond the paper")]
    );
    assert_eq!(
        c(&format!(
            "    // from docs/b{md} \"The wire\n    // contract\" alone"
        )),
        vec![one(1, &format!("docs/b{md}"), "The wire contract")]
    );
    assert_eq!(
        c(&format!("# a script's note: README{md} \"Deploying\"\n")),
        vec![one(1, &format!("README{md}"), "Deploying")]
    );
    // not citations: a list of paths, another extension, no quote, no gap, an open quote
    assert!(c(&format!("[\"README{md}\", \"CHANGELOG{md}\"]")).is_empty());
    assert!(c(&format!("notes{md}x \"Title\"")).is_empty());
    assert!(c(&format!("see README{md} for more")).is_empty());
    assert!(c(&format!("README{md}\"x\"")).is_empty());
    assert!(c(&format!("README{md} \"never\n\nclosed")).is_empty());
}

#[test]
fn stray_mentions_of_the_old_contract_are_found() {
    let spec = concat!("SPEC", ".md");
    let shared = concat!("..", "/shared");
    let lines = |text: &str, file: &str| -> Vec<usize> {
        stray_mentions(text, file)
            .into_iter()
            .map(|(l, _)| l)
            .collect()
    };
    assert_eq!(
        lines(&format!("// {spec} \"Discrete time\"\n// ok"), "a.rs"),
        vec![1]
    );
    assert_eq!(lines(&format!("x\n{shared}/{spec}"), "a.rs"), vec![2, 2]);
    let good = concat!("docs/", "spec", ".md");
    assert!(lines(&format!("// {good} \"Discrete time\""), "a.rs").is_empty());
    // a relative link from docs/ that lands on it is fine; from elsewhere it is not
    let rel = concat!("spec", ".md");
    assert!(lines(&format!("[the laws]({rel})"), "docs/faults.md").is_empty());
    assert_eq!(lines(&format!("[the laws]({rel})"), "README.md"), vec![1]);
    // another file whose name ends the same is not a mention
    assert!(lines(&format!("my{rel} and {good}x"), "a.md").is_empty());
}

#[test]
fn paths_resolve_inside_the_root_only() {
    assert_eq!(
        normalize("docs", "faults.md").as_deref(),
        Some("docs/faults.md")
    );
    assert_eq!(
        normalize("docs", "../README.md").as_deref(),
        Some("README.md")
    );
    assert_eq!(normalize("", "./graphs/").as_deref(), Some("graphs"));
    assert_eq!(
        normalize("docs", "/BENCHMARKS.md").as_deref(),
        Some("BENCHMARKS.md")
    );
    assert_eq!(normalize("", "../x.md"), None);
    assert!(is_line_anchor("L12") && is_line_anchor("L12-L20"));
    assert!(!is_line_anchor("intro") && !is_line_anchor("L") && !is_line_anchor("L1-2"));
    assert!(cites_sections("a/b.rs") && cites_sections(".ci/run") && !cites_sections("x.png"));
    assert!(!is_checked("vendor/zenoh/README.md") && !is_checked("CHANGELOG.md"));
}

/// One crate of the layer diagram in docs/architecture.md "The crates and their layers":
/// its name, the group it is drawn in (0 the top), and the swarm crates it says it imports.
#[derive(Debug)]
struct Drawn {
    name: String,
    group: usize,
    imports: BTreeSet<String>,
}

/// The diagram's crates, read from its columns (`layer`, `crate (folder)`, `imports`,
/// at the offsets of the header's dashes); a parenthesised import is no swarm crate.
fn layer_diagram(md: &str) -> Result<Vec<Drawn>, String> {
    let start = md
        .find("## The crates and their layers")
        .ok_or("no heading \"The crates and their layers\"")?;
    let body = &md[start..];
    let fence = body.find("```text\n").ok_or("no ```text block")? + "```text\n".len();
    let block = &body[fence..fence + body[fence..].find("```").ok_or("an open block")?];
    let mut lines = block.lines();
    lines.next().ok_or("no header line")?;
    let dashes = lines.next().ok_or("no dashes line")?;
    let cols: Vec<usize> = dashes
        .match_indices(' ')
        .filter(|(i, _)| dashes.as_bytes().get(i + 1) == Some(&b'-'))
        .map(|(i, _)| i + 1)
        .collect();
    let [krate, imports] = cols[..] else {
        return Err(format!("three columns expected under {dashes:?}"));
    };
    let (mut out, mut group) = (Vec::<Drawn>::new(), 0);
    for line in lines {
        let cell = |a: usize, b: usize| line.get(a..b.min(line.len())).unwrap_or("").trim();
        if cell(krate, imports) == "|" {
            group += 1;
            continue;
        }
        let name = cell(krate, imports);
        if !name.is_empty() {
            let name = name.split_whitespace().next().unwrap_or("").to_string();
            out.push(Drawn {
                name,
                group,
                imports: BTreeSet::new(),
            });
        }
        let last = out
            .last_mut()
            .ok_or(format!("imports before a crate: {line:?}"))?;
        for i in cell(imports, usize::MAX).split(',').map(str::trim) {
            if !i.is_empty() && !i.starts_with('(') {
                last.imports.insert(i.to_string());
            }
        }
    }
    Ok(out)
}

/// The swarm crates each workspace crate depends on, from `cargo metadata`: its normal
/// dependencies (for `swarm-examples`, which has none, its dev-dependencies, as the
/// diagram says).
fn swarm_dependencies() -> HashMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let ours: BTreeSet<&str> = packages
        .iter()
        .filter(|p| !p["manifest_path"].as_str().unwrap().contains("/vendor/"))
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    packages
        .iter()
        .filter(|p| ours.contains(p["name"].as_str().unwrap()))
        .map(|p| {
            let name = p["name"].as_str().unwrap();
            let kind = if name == "swarm-examples" { "dev" } else { "" };
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].as_str().unwrap_or("") == kind)
                .map(|d| d["name"].as_str().unwrap())
                .filter(|d| ours.contains(d))
                .map(String::from)
                .collect();
            (name.to_string(), deps)
        })
        .collect()
}

/// The layer diagram is the workspace's: every crate drawn once with exactly the swarm
/// crates its `Cargo.toml` imports, each of them in a group drawn below its own, and no
/// crate imports a process of its own (CONTRIBUTING.md "Which crate may import which").
#[test]
fn the_layer_diagram_is_the_workspaces_dependency_graph() {
    let md = std::fs::read_to_string(root().join("docs/architecture.md")).unwrap();
    let drawn = layer_diagram(&md).unwrap_or_else(|e| panic!("docs/architecture.md: {e}"));
    let deps = swarm_dependencies();
    let group: HashMap<&str, usize> = drawn.iter().map(|d| (d.name.as_str(), d.group)).collect();
    let mut wrong = Vec::new();
    let mut names: Vec<&str> = deps.keys().map(String::as_str).collect();
    names.sort_unstable();
    let mut drawn_names: Vec<&str> = drawn.iter().map(|d| d.name.as_str()).collect();
    drawn_names.sort_unstable();
    if names != drawn_names {
        wrong.push(format!(
            "the crates drawn {drawn_names:?} are not the workspace's {names:?}"
        ));
    }
    for d in &drawn {
        let Some(real) = deps.get(&d.name) else {
            continue;
        };
        if *real != d.imports {
            wrong.push(format!(
                "{} is drawn importing {:?}, its Cargo.toml imports {:?}",
                d.name, d.imports, real
            ));
        }
        for i in real {
            if group.get(i.as_str()).is_some_and(|&g| g <= d.group) {
                wrong.push(format!(
                    "{} imports {i}, which is not in a layer below it",
                    d.name
                ));
            }
            if ["swarm-bridge", "swarm-view", "vehicle-sim", "vehicle-plant"].contains(&i.as_str())
            {
                wrong.push(format!("{} imports {i}, a process of its own", d.name));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "docs/architecture.md \"The crates and their layers\":\n{}",
        wrong.join("\n")
    );
}

/// The diagram reader finds each crate's group and imports, continuation lines included,
/// so that the test above fails on a wrong edge rather than reading nothing.
#[test]
fn the_layer_diagram_reader_reads_columns_and_groups() {
    let md = "## The crates and their layers\n\n```text\nlayer  crate        imports\n-----  -----------  -------\ntop    a (a/)       b,\n                    c\n         |\nlow    b (b/)       (x)\n       c (c/)\n```\n";
    let d = layer_diagram(md).unwrap();
    assert_eq!(d.len(), 3, "{d:?}");
    assert_eq!((d[0].name.as_str(), d[0].group), ("a", 0));
    assert_eq!(
        d[0].imports,
        BTreeSet::from(["b".to_string(), "c".to_string()])
    );
    assert_eq!(
        (d[1].name.as_str(), d[1].group, d[1].imports.len()),
        ("b", 1, 0)
    );
    assert_eq!((d[2].name.as_str(), d[2].group), ("c", 1));
}
