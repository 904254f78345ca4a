//! The one way hemoflux writes a file: all or nothing, durable, and never through a planted link.
//!
//! Each body goes to a new temporary file beside its target, created exclusively (`O_CREAT|O_EXCL`:
//! an existing file or symbolic link of that name is never opened, so a link planted where a
//! temporary file will be cannot redirect the write), is flushed to disk (`fsync`), and is then
//! renamed over the target; the directory is flushed after the renames so that they survive a crash.
//! A rename replaces a link at the target itself, never what it points to. A failure before the
//! renames removes every temporary file and leaves every target as it was.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes temporary files of one process.
static SEQUENCE: AtomicU64 = AtomicU64::new(0);

/// Attempts at a fresh temporary name before giving up (each one taken means something else made a
/// file of that name in between).
const ATTEMPTS: usize = 16;

/// Creates a new temporary file beside `target` with a name no other writer uses.
fn create_temporary(target: &Path) -> io::Result<(PathBuf, File)> {
    let dir = target.parent().unwrap_or_else(|| Path::new("."));
    let name = target
        .file_name()
        .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    let mut last = None;
    for _ in 0..ATTEMPTS {
        let tmp = dir.join(format!(
            ".{name}.{}.{}.tmp",
            std::process::id(),
            SEQUENCE.fetch_add(1, Ordering::Relaxed)
        ));
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or_else(|| io::Error::other("no temporary name was free")))
}

/// Writes every `(path, body)` as described in the module documentation: all bodies to temporary
/// files first, then each renamed into place.
///
/// # Errors
/// The first I/O error; no temporary file is left, and before the first rename no target changes.
pub fn write_files(files: &[(&Path, &[u8])]) -> io::Result<()> {
    let mut staged: Vec<PathBuf> = Vec::with_capacity(files.len());
    let cleanup = |staged: &[PathBuf]| {
        for t in staged {
            let _ = fs::remove_file(t);
        }
    };
    for (path, body) in files {
        let written = create_temporary(path).and_then(|(tmp, mut f)| {
            staged.push(tmp);
            f.write_all(body)?;
            f.sync_all()
        });
        if let Err(e) = written {
            cleanup(&staged);
            return Err(e);
        }
    }
    for ((path, _), tmp) in files.iter().zip(&staged) {
        if let Err(e) = fs::rename(tmp, path) {
            cleanup(&staged);
            return Err(e);
        }
    }
    let mut dirs: Vec<&Path> = files
        .iter()
        .map(|(p, _)| p.parent().unwrap_or_else(|| Path::new(".")))
        .collect();
    dirs.dedup();
    for d in dirs {
        // Directories can be opened for reading and flushed on Unix; elsewhere this is best effort.
        if let Ok(f) = File::open(if d.as_os_str().is_empty() {
            Path::new(".")
        } else {
            d
        }) {
            let _ = f.sync_all();
        }
    }
    Ok(())
}

/// [`write_files`] for one file.
///
/// # Errors
/// As [`write_files`].
pub fn write_file(path: &Path, body: &[u8]) -> io::Result<()> {
    write_files(&[(path, body)])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("hemoflux-atomic-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn writes_every_file_and_leaves_no_temporary() {
        let dir = scratch("ok");
        let (a, b) = (dir.join("a.csv"), dir.join("b.json"));
        fs::write(&a, "old").unwrap();
        write_files(&[(&a, b"new a"), (&b, b"new b")]).unwrap();
        assert_eq!(fs::read_to_string(&a).unwrap(), "new a");
        assert_eq!(fs::read_to_string(&b).unwrap(), "new b");
        let names: Vec<String> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    /// A link planted where the earlier writers put their temporary file (`.NAME.tmp`) and links
    /// planted at every name this process could pick next are not followed: the victim is intact.
    #[cfg(unix)]
    #[test]
    fn a_planted_link_is_not_followed() {
        let dir = scratch("link");
        let victim = dir.join("victim");
        fs::write(&victim, "precious").unwrap();
        let target = dir.join("profile.csv");
        std::os::unix::fs::symlink(&victim, dir.join(".profile.csv.tmp")).unwrap();
        let next = SEQUENCE.load(Ordering::Relaxed);
        for k in next..next + 4 {
            std::os::unix::fs::symlink(
                &victim,
                dir.join(format!(".profile.csv.{}.{k}.tmp", std::process::id())),
            )
            .unwrap();
        }
        write_file(&target, b"profile").unwrap();
        assert_eq!(fs::read_to_string(&victim).unwrap(), "precious");
        assert_eq!(fs::read_to_string(&target).unwrap(), "profile");
    }

    #[test]
    fn a_failure_changes_no_target() {
        let dir = scratch("fail");
        let a = dir.join("a");
        fs::write(&a, "old").unwrap();
        let missing = dir.join("no-such-dir").join("b");
        assert!(write_files(&[(&a, b"new"), (&missing, b"x")]).is_err());
        assert_eq!(fs::read_to_string(&a).unwrap(), "old");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
    }
}
