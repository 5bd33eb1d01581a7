//! Output directories that visforce can prove it made: a marker file in each, a lock beside
//! each, and removal that deletes only what visforce wrote (SPEC §5: visforce never deletes or
//! replaces a directory it did not create).
//!
//! A run directory holds [`MARKER`], a short text naming its kind, a run id and the files that
//! kind may contain. A directory is *replaceable* when it is absent, empty, or marked and every
//! entry in it is either one of its kind's files or a marked directory that is itself
//! replaceable (a paper directory holds run directories). Anything else — a user's notes
//! dropped into `out/flat/`, a directory that merely contains a `summary.json` — makes it
//! foreign, and visforce refuses to touch it.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Component, Path, PathBuf};

use anyhow::{anyhow, Context};

use crate::Failure;

/// The marker file in every directory visforce creates.
pub const MARKER: &str = ".visforce-run";

/// The first line of a marker file and of a lock file.
const MARKER_HEADER: &str = "visforce output directory";
const LOCK_HEADER: &str = "visforce lock";

/// What a marked directory holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One `visforce run`: log, summary, figures.
    Run,
    /// One `visforce paper` (or `faults`) suite: a report and run directories.
    Suite,
    /// Camera frames saved by `--frames`.
    Frames,
}

impl Kind {
    fn as_str(self) -> &'static str {
        match self {
            Kind::Run => "run",
            Kind::Suite => "suite",
            Kind::Frames => "frames",
        }
    }

    fn parse(text: &str) -> Option<Self> {
        Some(match text {
            "run" => Kind::Run,
            "suite" => Kind::Suite,
            "frames" => Kind::Frames,
            _ => return None,
        })
    }

    /// Whether a plain file of this name belongs to a directory of this kind.
    fn owns_file(self, name: &str) -> bool {
        match self {
            Kind::Run => matches!(
                name,
                "log.csv"
                    | "summary.json"
                    | "force.svg"
                    | "force.png"
                    | "path.svg"
                    | "path.png"
                    | "frame.png"
            ),
            Kind::Suite => name == "report.md" || name == "summaries.jsonl",
            Kind::Frames => {
                name == "reference.png" || (name.starts_with("frame-") && name.ends_with(".png"))
            }
        }
    }
}

/// A run id: the process and the time, unique enough to tell two runs apart.
pub fn new_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{}-{nanos}", std::process::id())
}

/// `dir` with `suffix` appended to its last component (`out/flat` → `out/flat.partial`).
pub fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.as_os_str().to_owned();
    name.push(suffix);
    PathBuf::from(name)
}

/// The kind recorded in `dir`'s marker, if `dir` is a directory visforce marked.
fn marked_kind(dir: &Path) -> Option<Kind> {
    let text = fs::read_to_string(dir.join(MARKER)).ok()?;
    let mut lines = text.lines();
    if !lines.next()?.starts_with(MARKER_HEADER) {
        return None;
    }
    lines
        .filter_map(|l| l.strip_prefix("kind = "))
        .find_map(Kind::parse)
}

/// The entries of `dir` that visforce did not write (paths), looking into marked
/// subdirectories of a suite. Empty when the directory is replaceable.
fn foreign_entries(dir: &Path, kind: Kind, found: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let path = entry.path();
        let file_type = entry.file_type()?;
        let name = name.to_string_lossy();
        if name == MARKER && file_type.is_file() {
            continue;
        }
        if file_type.is_file() && kind.owns_file(&name) {
            continue;
        }
        if file_type.is_dir() && kind == Kind::Suite {
            // A run inside a suite: its own marked directory, or a partial one of a run that
            // the suite's process was writing.
            if let Some(inner) = marked_kind(&path) {
                foreign_entries(&path, inner, found)?;
                continue;
            }
        }
        found.push(path);
    }
    Ok(())
}

/// Why `dir` may not be replaced, or `None` when it is absent, empty or wholly visforce's.
fn replace_obstacle(dir: &Path, kind: Kind) -> Option<String> {
    let meta = match fs::symlink_metadata(dir) {
        Ok(m) => m,
        Err(_) => return None,
    };
    if !meta.is_dir() {
        return Some("exists and is not a directory".to_owned());
    }
    let empty = fs::read_dir(dir)
        .map(|mut d| d.next().is_none())
        .unwrap_or(false);
    if empty {
        return None;
    }
    let Some(found_kind) = marked_kind(dir) else {
        return Some(format!(
            "exists and was not made by visforce (no {MARKER} marker in it)"
        ));
    };
    if found_kind != kind {
        return Some(format!(
            "is a visforce {} directory, not a {} directory",
            found_kind.as_str(),
            kind.as_str()
        ));
    }
    let mut foreign = Vec::new();
    if let Err(e) = foreign_entries(dir, kind, &mut foreign) {
        return Some(format!("cannot be read: {e}"));
    }
    if foreign.is_empty() {
        return None;
    }
    let shown: Vec<String> = foreign
        .iter()
        .take(3)
        .map(|p| p.display().to_string())
        .collect();
    let more = if foreign.len() > 3 {
        format!(" and {} more", foreign.len() - 3)
    } else {
        String::new()
    };
    Some(format!(
        "holds files visforce did not write ({}{more})",
        shown.join(", ")
    ))
}

/// Refuses (exit 2) unless `dir` is absent, empty, or a `kind` directory visforce wrote in full.
pub fn check_replaceable(dir: &Path, kind: Kind, what: &str) -> Result<(), Failure> {
    match replace_obstacle(dir, kind) {
        None => Ok(()),
        Some(reason) => Err(Failure::input(anyhow!(
            "{what} {}: {reason}: not replacing it (choose another directory, or move it away)",
            dir.display()
        ))),
    }
}

/// Refuses (exit 2) a path that would put the output on top of the working directory or one of
/// its parents, or that ends in `..`.
pub fn check_output_path(dir: &Path, what: &str) -> Result<(), Failure> {
    let refuse = |why: &str| Err(Failure::input(anyhow!("{what} {}: {why}", dir.display())));
    if dir.as_os_str().is_empty() {
        return refuse("an empty path");
    }
    if matches!(
        dir.components().next_back(),
        Some(Component::ParentDir | Component::CurDir | Component::RootDir) | None
    ) {
        return refuse("must name a directory of its own (not `.`, `..` or `/`)");
    }
    let here = std::env::current_dir().ok();
    let target = absolute(dir);
    if let (Some(here), Some(target)) = (here, target) {
        if here.starts_with(&target) {
            return refuse("is the working directory or one of its parents");
        }
    }
    Ok(())
}

/// `path` made absolute and lexically normalised (`.` and `..` resolved), with the deepest
/// existing ancestor canonicalised so that symbolic links compare equal.
pub fn absolute(path: &Path) -> Option<PathBuf> {
    let joined = if path.is_absolute() {
        path.to_owned()
    } else {
        std::env::current_dir().ok()?.join(path)
    };
    let mut normal = PathBuf::new();
    for c in joined.components() {
        match c {
            Component::ParentDir => {
                normal.pop();
            }
            Component::CurDir => {}
            other => normal.push(other),
        }
    }
    // Canonicalise the longest existing prefix, keep the rest as written.
    let mut existing = normal.clone();
    let mut rest = Vec::new();
    while !existing.exists() {
        let name = existing.file_name()?.to_owned();
        rest.push(name);
        existing.pop();
    }
    let mut out = existing.canonicalize().ok()?;
    for name in rest.into_iter().rev() {
        out.push(name);
    }
    Some(out)
}

/// Whether `a` and `b` overlap: one is `b` itself or inside the other.
pub fn overlaps(a: &Path, b: &Path) -> bool {
    match (absolute(a), absolute(b)) {
        (Some(a), Some(b)) => a.starts_with(&b) || b.starts_with(&a),
        _ => false,
    }
}

/// Creates `dir` (which must not exist) and its marker.
pub fn create_marked(dir: &Path, kind: Kind, run_id: &str) -> anyhow::Result<()> {
    fs::create_dir(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_marker(dir, kind, run_id)
}

/// Marks an existing directory (empty, or visforce's) as `kind`.
pub fn write_marker(dir: &Path, kind: Kind, run_id: &str) -> anyhow::Result<()> {
    let text = format!(
        "{MARKER_HEADER} (visforce {}): visforce may replace or delete this directory and what it wrote in it\nkind = {}\nid = {run_id}\n",
        env!("CARGO_PKG_VERSION"),
        kind.as_str()
    );
    fs::write(dir.join(MARKER), text).with_context(|| format!("marking {}", dir.display()))
}

/// Deletes what visforce wrote in `dir` and then `dir` itself; leaves anything else in place
/// and then fails (the callers have checked with [`check_replaceable`] first, under the lock).
pub fn remove_marked(dir: &Path) -> anyhow::Result<()> {
    if !dir.exists() {
        return Ok(());
    }
    let kind = marked_kind(dir);
    for entry in fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let path = entry.path();
        let file_type = entry.file_type()?;
        if file_type.is_dir() && kind == Some(Kind::Suite) && marked_kind(&path).is_some() {
            remove_marked(&path)?;
        } else if file_type.is_file() && kind.is_some_and(|k| k.owns_file(&name)) && name != MARKER
        {
            fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
        }
    }
    let marker = dir.join(MARKER);
    if marker.exists() {
        fs::remove_file(&marker).with_context(|| format!("removing {}", marker.display()))?;
    }
    fs::remove_dir(dir).with_context(|| {
        format!(
            "removing {}: it holds files visforce did not write, left in place",
            dir.display()
        )
    })
}

/// Removes the files a frames directory of visforce's holds (not the directory).
pub fn clear_frames(dir: &Path) -> anyhow::Result<()> {
    for entry in fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry?;
        let name = entry.file_name();
        if entry.file_type()?.is_file() && Kind::Frames.owns_file(&name.to_string_lossy()) {
            fs::remove_file(entry.path())?;
        }
    }
    Ok(())
}

/// An exclusive lock on an output directory: the file `DIR.lock` beside it, locked with
/// `flock` (released by the kernel if the process dies) and holding the owner's pid.
/// Dropping it removes the file.
#[derive(Debug)]
pub struct OutputLock {
    file: File,
    path: PathBuf,
}

impl OutputLock {
    /// Locks `dir` (exit 2 naming the holder's pid when another process has it).
    pub fn acquire(dir: &Path, what: &str) -> Result<Self, Failure> {
        let path = sibling(dir, ".lock");
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))
                .map_err(Failure::environment)?;
        }
        // A lock file unlinked by its previous holder between our open and our lock is not the
        // lock any more: retry until the locked file is the one at `path`.
        for _ in 0..16 {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .with_context(|| format!("opening the lock {}", path.display()))
                .map_err(Failure::environment)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    let pid = text
                        .lines()
                        .find_map(|l| l.strip_prefix("pid = "))
                        .unwrap_or("unknown");
                    return Err(Failure::input(anyhow!(
                        "{what} {}: in use by another visforce process (pid {pid}, lock {})",
                        dir.display(),
                        path.display()
                    )));
                }
                Err(fs::TryLockError::Error(e)) => {
                    return Err(Failure::environment(
                        anyhow::Error::new(e).context(format!("locking {}", path.display())),
                    ))
                }
            }
            let same = match (fs::metadata(&path), file.metadata()) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            if !(text.is_empty() || text.starts_with(LOCK_HEADER)) {
                return Err(Failure::input(anyhow!(
                    "{what} {}: {} exists and is not a visforce lock: not touching it",
                    dir.display(),
                    path.display()
                )));
            }
            let record = format!("{LOCK_HEADER}\npid = {}\n", std::process::id());
            let written = file
                .set_len(0)
                .and_then(|()| file.seek(SeekFrom::Start(0)))
                .and_then(|_| file.write_all(record.as_bytes()))
                .and_then(|()| file.flush());
            written
                .with_context(|| format!("writing the lock {}", path.display()))
                .map_err(Failure::environment)?;
            return Ok(Self { file, path });
        }
        Err(Failure::environment(anyhow!(
            "locking {}: the lock file kept changing",
            path.display()
        )))
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Unlink while still holding the lock; a waiter that opened the old file sees that it
        // is no longer at the path and retries.
        let _ = fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("visforce-outdir-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn an_unmarked_directory_with_a_summary_is_foreign() {
        let root = temp("foreign");
        let dir = root.join("p");
        fs::create_dir_all(dir.join("s")).unwrap();
        fs::write(dir.join("summary.json"), "{}").unwrap();
        let err = check_replaceable(&dir, Kind::Run, "--out").unwrap_err();
        assert_eq!(err.code(), 2);
        assert!(format!("{:#}", err.error()).contains("not made by visforce"));
        assert!(dir.join("s").exists());
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_marked_run_directory_is_replaced_and_a_user_file_in_it_stops_that() {
        let root = temp("marked");
        let dir = root.join("run");
        create_marked(&dir, Kind::Run, "id").unwrap();
        fs::write(dir.join("log.csv"), "t\n").unwrap();
        assert!(check_replaceable(&dir, Kind::Run, "--out").is_ok());
        fs::write(dir.join("notes.txt"), "mine").unwrap();
        let err = check_replaceable(&dir, Kind::Run, "--out").unwrap_err();
        assert!(format!("{:#}", err.error()).contains("notes.txt"));
        // Removal deletes what visforce wrote and keeps the user's file (and the directory).
        assert!(remove_marked(&dir).is_err());
        assert!(dir.join("notes.txt").exists());
        assert!(!dir.join("log.csv").exists());
        fs::remove_file(dir.join("notes.txt")).unwrap();
        remove_marked(&dir).unwrap();
        assert!(!dir.exists());
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_suite_owns_its_marked_runs_but_not_a_stray_directory() {
        let root = temp("suite");
        let dir = root.join("paper");
        create_marked(&dir, Kind::Suite, "id").unwrap();
        fs::write(dir.join("report.md"), "#").unwrap();
        create_marked(&dir.join("flat"), Kind::Run, "id").unwrap();
        fs::write(dir.join("flat").join("summary.json"), "{}").unwrap();
        assert!(check_replaceable(&dir, Kind::Suite, "--out").is_ok());
        assert!(check_replaceable(&dir, Kind::Run, "--out").is_err());
        fs::create_dir(dir.join("sloped")).unwrap();
        fs::write(dir.join("sloped").join("summary.json"), "{}").unwrap();
        assert!(check_replaceable(&dir, Kind::Suite, "--out").is_err());
        fs::remove_dir_all(dir.join("sloped")).unwrap();
        remove_marked(&dir).unwrap();
        assert!(!dir.exists());
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn the_working_directory_and_its_parents_are_refused() {
        for bad in [".", "..", "/", "a/..", ""] {
            assert!(check_output_path(Path::new(bad), "--out").is_err(), "{bad}");
        }
        let here = std::env::current_dir().unwrap();
        assert!(check_output_path(&here, "--out").is_err());
        assert!(check_output_path(here.parent().unwrap(), "--out").is_err());
        assert!(check_output_path(Path::new("out/flat"), "--out").is_ok());
    }

    #[test]
    fn overlap_is_detected_through_dot_segments() {
        assert!(overlaps(Path::new("out/x"), Path::new("out/./x")));
        assert!(overlaps(Path::new("out/x/frames"), Path::new("out/x")));
        assert!(overlaps(Path::new("out"), Path::new("out/x/../x")));
        assert!(!overlaps(Path::new("out/x"), Path::new("out/y")));
    }

    #[test]
    fn a_second_lock_names_the_first_holder_and_the_lock_goes_with_its_holder() {
        let root = temp("lock");
        let dir = root.join("run");
        let first = OutputLock::acquire(&dir, "--out").unwrap();
        let err = OutputLock::acquire(&dir, "--out").unwrap_err();
        let text = format!("{:#}", err.error());
        assert!(
            text.contains(&format!("pid {}", std::process::id())),
            "{text}"
        );
        assert_eq!(err.code(), 2);
        drop(first);
        assert!(!sibling(&dir, ".lock").exists());
        let again = OutputLock::acquire(&dir, "--out").unwrap();
        drop(again);
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_foreign_lock_file_is_left_alone() {
        let root = temp("foreignlock");
        let dir = root.join("run");
        fs::write(sibling(&dir, ".lock"), "my data").unwrap();
        assert!(OutputLock::acquire(&dir, "--out").is_err());
        assert_eq!(
            fs::read_to_string(sibling(&dir, ".lock")).unwrap(),
            "my data"
        );
        fs::remove_dir_all(root).unwrap();
    }
}
