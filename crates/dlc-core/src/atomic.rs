//! Writing files and directories so that a reader (or a later run) sees either the old content or the new,
//! never half of it: everything goes to a temporary sibling first and is renamed into place.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// An I/O failure with the action and the path it concerned.
#[derive(Debug, thiserror::Error)]
#[error("{action} {}: {source}", path.display())]
pub struct IoError {
    /// What was being done (`create`, `write`, `rename`, ...).
    pub action: &'static str,
    /// The path concerned.
    pub path: PathBuf,
    /// The OS error.
    #[source]
    pub source: std::io::Error,
}

/// A closure building an [`IoError`] for `action` on `path` (for `map_err`).
pub fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> IoError + use<> {
    let path = path.to_path_buf();
    move |source| IoError { action, path, source }
}

/// True when `a` and `b` name the same folder or file (compared canonically when both exist, as written
/// otherwise).
pub fn same_path(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// A unique suffix for temporary names: process id, a per-process counter and the clock.
fn nonce() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let t =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    format!("{}-{n}-{t}", std::process::id())
}

fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn name_of(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "file".into())
}

/// A hidden temporary path beside `path` (same folder, so the final rename is atomic):
/// `.<name>.tmp-<nonce>.<ext>`, ending in `path`'s extension so that writers which pick a format by the
/// file name (image encoders) still do.
pub fn temp_path(path: &Path) -> PathBuf {
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    parent_of(path).join(format!(".{}.tmp-{}{ext}", name_of(path), nonce()))
}

/// Renames the finished temporary file `tmp` (from [`temp_path`]) onto `path`; on failure `tmp` is removed.
pub fn persist(tmp: &Path, path: &Path) -> Result<(), IoError> {
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        io("rename into place", path)(e)
    })
}

/// A file being written: bytes go to a hidden temporary sibling (`.<name>.tmp-<nonce>`), and
/// [`AtomicFile::commit`] flushes, syncs and renames it onto the final path. Dropped without a commit, the
/// temporary file is removed.
#[derive(Debug)]
pub struct AtomicFile {
    tmp: PathBuf,
    path: PathBuf,
    w: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (its folder is created when missing).
    pub fn create(path: impl Into<PathBuf>) -> Result<AtomicFile, IoError> {
        let path = path.into();
        let parent = parent_of(&path);
        std::fs::create_dir_all(&parent).map_err(io("create directory", &parent))?;
        let tmp = temp_path(&path);
        let f = File::create(&tmp).map_err(io("create", &tmp))?;
        Ok(AtomicFile { tmp, path, w: Some(BufWriter::with_capacity(1 << 20, f)) })
    }

    /// Appends bytes.
    pub fn write(&mut self, bytes: &[u8]) -> Result<(), IoError> {
        match self.w.as_mut() {
            Some(w) => w.write_all(bytes).map_err(io("write", &self.tmp)),
            None => Ok(()),
        }
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> Result<(), IoError> {
        let Some(w) = self.w.take() else { return Ok(()) };
        let f = w.into_inner().map_err(|e| IoError {
            action: "write",
            path: self.tmp.clone(),
            source: e.into_error(),
        })?;
        f.sync_all().map_err(io("sync", &self.tmp))?;
        drop(f);
        persist(&self.tmp, &self.path)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.w.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes a whole file atomically (temporary sibling, sync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let mut f = AtomicFile::create(path)?;
    f.write(bytes)?;
    f.commit()
}

/// Writes a directory atomically: `write` fills a fresh temporary sibling directory, which then replaces
/// `dir` by rename (an existing `dir` is moved aside first and removed afterwards). On any error the
/// temporary directory is removed and `dir` is left as it was.
pub fn write_dir_atomic<E: From<IoError>>(
    dir: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let parent = parent_of(dir);
    std::fs::create_dir_all(&parent).map_err(io("create directory", &parent))?;
    let name = name_of(dir);
    let nonce = nonce();
    let tmp = parent.join(format!(".{name}.tmp-{nonce}"));
    std::fs::create_dir_all(&tmp).map_err(io("create directory", &tmp))?;
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let old = parent.join(format!(".{name}.old-{nonce}"));
    let had_old = dir.exists();
    if had_old && let Err(e) = std::fs::rename(dir, &old) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(io("move aside", dir)(e).into());
    }
    if let Err(e) = std::fs::rename(&tmp, dir) {
        if had_old {
            let _ = std::fs::rename(&old, dir);
        }
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(io("rename into place", dir)(e).into());
    }
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dlc-core-atomic-{tag}-{}", nonce()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_file_is_replaced_whole_and_an_uncommitted_one_leaves_nothing() {
        let d = scratch("file");
        let p = d.join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let mut f = AtomicFile::create(d.join("b.csv")).unwrap();
        f.write(b"half").unwrap();
        drop(f);
        assert_eq!(names(&d), vec!["a.json"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_failed_directory_write_keeps_the_old_directory() {
        let d = scratch("dir");
        let target = d.join("report");
        write_dir_atomic::<IoError>(&target, |tmp| {
            std::fs::write(tmp.join("x"), b"1").map_err(io("write", tmp))
        })
        .unwrap();
        let failed = write_dir_atomic::<IoError>(&target, |tmp| {
            std::fs::write(tmp.join("x"), b"2").map_err(io("write", tmp))?;
            Err(io("write", tmp)(std::io::Error::other("disk full")))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(target.join("x")).unwrap(), b"1");
        assert_eq!(names(&d), vec!["report"], "no temporary folder left behind");
        write_dir_atomic::<IoError>(&target, |tmp| {
            std::fs::write(tmp.join("y"), b"3").map_err(io("write", tmp))
        })
        .unwrap();
        assert_eq!(names(&target), vec!["y"]);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
