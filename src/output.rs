//! Writing output without losing what is already there.
//!
//! - An output path may not name one of the command's inputs, nor another of its outputs
//!   ([`Outputs::claim`]); the check compares resolved paths and file identities, so a symlink
//!   or hard link to an input is caught too.
//! - A regular file (or a path that does not exist yet) is replaced atomically: a uniquely named
//!   sibling temporary file is written, flushed to disk, given the old file's permissions and
//!   renamed over the target, and the folder is synced. A read-only file is refused.
//! - A symlink is followed: the file it points to is replaced, the link stays.
//! - A device or FIFO (`/dev/null`, `/dev/stdout`, a named pipe) is written through, never
//!   renamed over.
//! - Printing to a closed pipe or a full disk is an error of the command, not a panic.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, bail};

/// The files a command reads and writes, to refuse an output that would destroy an input.
#[derive(Default)]
pub struct Outputs {
    inputs: Vec<(PathBuf, Identity)>,
    outputs: Vec<(PathBuf, Identity)>,
}

/// Where a path leads: its resolved location and, if it exists, the file's device and inode.
#[derive(Clone, Debug, PartialEq)]
struct Identity {
    resolved: PathBuf,
    inode: Option<(u64, u64)>,
}

impl Identity {
    fn of(path: &Path) -> Self {
        let resolved = resolve(path);
        let inode = fs::metadata(&resolved).ok().map(|m| (m.dev(), m.ino()));
        Self { resolved, inode }
    }

    fn same(&self, other: &Identity) -> bool {
        self.resolved == other.resolved || (self.inode.is_some() && self.inode == other.inode)
    }
}

/// `path` with symlinks followed and made absolute (the last component may not exist yet).
fn resolve(path: &Path) -> PathBuf {
    if let Ok(p) = fs::canonicalize(path) {
        return p;
    }
    // A dangling symlink: follow it by hand (bounded), else resolve the parent.
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match fs::read_link(&p) {
            Ok(target) => {
                p = match p.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                }
            }
            Err(_) => break,
        }
    }
    let parent = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match (fs::canonicalize(parent), p.file_name()) {
        (Ok(dir), Some(name)) => dir.join(name),
        _ => p,
    }
}

impl Outputs {
    /// A command reading `inputs` (files that do not exist are ignored).
    pub fn reading<'a>(inputs: impl IntoIterator<Item = &'a Path>) -> Self {
        Self {
            inputs: inputs
                .into_iter()
                .map(|p| (p.to_path_buf(), Identity::of(p)))
                .collect(),
            outputs: Vec::new(),
        }
    }

    /// Registers `path` as an output; an error if it is an input, an output already claimed, or
    /// a read-only file (refused before anything is run or written).
    pub fn claim(&mut self, path: &Path) -> anyhow::Result<()> {
        let id = Identity::of(path);
        if let Some((input, _)) = self.inputs.iter().find(|(_, i)| i.same(&id)) {
            bail!(
                "{}: this output would overwrite the input {}; choose another output path",
                path.display(),
                input.display()
            );
        }
        if let Some((other, _)) = self.outputs.iter().find(|(_, o)| o.same(&id)) {
            bail!(
                "{}: the same file is given for two outputs (also {}); choose distinct paths",
                path.display(),
                other.display()
            );
        }
        if fs::metadata(&id.resolved).is_ok_and(|m| m.is_file() && m.permissions().readonly()) {
            bail!(read_only(path));
        }
        self.outputs.push((path.to_path_buf(), id));
        Ok(())
    }
}

/// The refusal of a read-only output.
fn read_only(path: &Path) -> String {
    format!(
        "{}: is read-only; not replaced (make it writable or choose another path)",
        path.display()
    )
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` as the module doc says (a failed write leaves any old file intact).
pub fn write_output(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let target = resolve(path);
    match fs::metadata(&target) {
        Ok(m) if m.is_dir() => bail!("{}: is a directory", path.display()),
        Ok(m) if !m.is_file() => {
            let mut f = OpenOptions::new()
                .write(true)
                .open(&target)
                .with_context(|| format!("{}: cannot open for writing", path.display()))?;
            f.write_all(bytes)
                .and_then(|()| f.flush())
                .with_context(|| format!("{}: cannot write", path.display()))
        }
        Ok(m) if m.permissions().readonly() => bail!(read_only(path)),
        Ok(m) => replace(path, &target, bytes, Some(m.permissions())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => replace(path, &target, bytes, None),
        Err(e) => Err(e).with_context(|| format!("{}: cannot write", path.display())),
    }
}

fn replace(
    shown: &Path,
    target: &Path,
    bytes: &[u8],
    permissions: Option<fs::Permissions>,
) -> anyhow::Result<()> {
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .with_context(|| format!("{}: not a file path", shown.display()))?;
    let tmp = dir.join(format!(
        ".{}.{}-{}.tmp",
        name.to_string_lossy(),
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| -> std::io::Result<()> {
        let mut f = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        f.write_all(bytes)?;
        if let Some(p) = permissions {
            f.set_permissions(p)?;
        }
        f.sync_all()?;
        fs::rename(&tmp, target)?;
        fs::File::open(dir)?.sync_all()
    })();
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("{}: cannot write", shown.display()));
    }
    Ok(())
}

/// Prints `text` to standard output; a closed pipe or a full disk is an error, not a panic.
pub fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("standard output: cannot write")
}

/// Writes a note to standard error (nothing if standard error is closed).
pub fn note(text: &str) {
    let _ = writeln!(std::io::stderr().lock(), "note: {text}");
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::{FileTypeExt, PermissionsExt};

    use super::*;

    #[test]
    fn outputs_refuse_inputs_links_and_duplicates() {
        let dir = tempfile::tempdir().expect("temp dir");
        let input = dir.path().join("s.toml");
        fs::write(&input, "x").expect("write");
        let link = dir.path().join("link.toml");
        std::os::unix::fs::symlink(&input, &link).expect("symlink");
        let hard = dir.path().join("hard.toml");
        fs::hard_link(&input, &hard).expect("hard link");
        let mut o = Outputs::reading([input.as_path()]);
        assert!(o.claim(&input).is_err());
        assert!(o.claim(&link).is_err());
        assert!(o.claim(&hard).is_err());
        let relative = dir.path().join(".").join("s.toml");
        assert!(o.claim(&relative).is_err());
        let out = dir.path().join("out.json");
        o.claim(&out).expect("a fresh output is fine");
        assert!(o.claim(&out).is_err(), "the same output twice");
        let locked = dir.path().join("locked.json");
        fs::write(&locked, "kept").expect("write");
        fs::set_permissions(&locked, fs::Permissions::from_mode(0o444)).expect("chmod");
        let e = o.claim(&locked).expect_err("a read-only output");
        assert!(format!("{e}").contains("is read-only"), "{e}");
    }

    #[test]
    fn writes_follow_links_keep_modes_and_refuse_read_only() {
        let dir = tempfile::tempdir().expect("temp dir");
        let real = dir.path().join("real.json");
        fs::write(&real, "old").expect("write");
        fs::set_permissions(&real, fs::Permissions::from_mode(0o640)).expect("chmod");
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink(&real, &link).expect("symlink");
        write_output(&link, b"new").expect("write through the link");
        assert!(fs::symlink_metadata(&link).expect("meta").is_symlink());
        assert_eq!(fs::read_to_string(&real).expect("read"), "new");
        let mode = fs::metadata(&real).expect("meta").permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        fs::set_permissions(&real, fs::Permissions::from_mode(0o440)).expect("chmod");
        assert!(write_output(&real, b"newer").is_err());
        assert_eq!(fs::read_to_string(&real).expect("read"), "new");
        let left: Vec<_> = fs::read_dir(dir.path())
            .expect("list")
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "no temporary files left behind");
    }

    #[test]
    fn devices_are_written_through_and_full_disks_are_errors() {
        write_output(Path::new("/dev/null"), b"x").expect("/dev/null");
        assert!(
            fs::metadata("/dev/null")
                .expect("meta")
                .file_type()
                .is_char_device()
        );
        if Path::new("/dev/full").exists() {
            let e = write_output(Path::new("/dev/full"), b"x").expect_err("full");
            assert!(format!("{e:#}").contains("/dev/full"), "{e:#}");
            assert!(!fs::metadata("/dev/full").expect("meta").is_file());
        }
    }
}
