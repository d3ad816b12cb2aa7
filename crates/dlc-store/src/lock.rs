//! The store's write lock: one writing process at a time per store folder.
//!
//! Every writer (a stage: ingest, label, features, train, evaluate, `dlc run`) holds a [`StoreLock`] while it
//! writes anything in the store folder: tables, `manifest.json`, `stages.json`, `labelling.json`, `models/`,
//! `train.json`. The lock is an exclusive advisory lock (`flock` on Unix, through `std::fs::File::lock`) on
//! `<store>/.lock`, released by the kernel when the holder exits, however it exits (a writer killed with
//! SIGKILL does not block the next one). The holder writes its pid, start time and command line into the
//! file, so a second writer can say who holds it. Readers never lock: they read only committed manifests.
//!
//! Within one process the lock is shared: acquiring it again for the same folder while a guard is alive
//! returns another handle to the same lock (so a command can take it for the whole stage and the library
//! calls below it, which take it too, do not deadlock on themselves).
//!
//! Advisory locks may not hold on network filesystems (NFS, SMB): there two machines can both write.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};

use crate::error::{Result, StoreError, io};
use crate::manifest::MANIFEST_FILE;

/// Name of the lock file at the store root (never deleted: removing it would break the lock).
pub const LOCK_FILE: &str = ".lock";

/// What to do when another process holds the lock.
#[derive(Clone, Copy)]
pub enum OnBusy<'a> {
    /// Fail at once with [`StoreError::Busy`].
    Fail,
    /// Call the function with a message naming the holder, then wait until the lock is free.
    Wait(&'a dyn Fn(&str)),
}

impl std::fmt::Debug for OnBusy<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OnBusy::Fail => "Fail",
            OnBusy::Wait(_) => "Wait",
        })
    }
}

/// The exclusive write lock of one store folder, held while the guard (or any clone of it) lives.
#[derive(Clone)]
pub struct StoreLock {
    held: Arc<Held>,
}

impl std::fmt::Debug for StoreLock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StoreLock").field("root", &self.held.root).finish()
    }
}

struct Held {
    /// Canonical path of the store folder.
    root: PathBuf,
    file: File,
}

/// The locks this process holds, by canonical store path.
static HELD: Mutex<Vec<(PathBuf, Weak<Held>)>> = Mutex::new(Vec::new());

impl Drop for Held {
    fn drop(&mut self) {
        // Under the registry's mutex, so that no thread of this process finds the entry gone while the file
        // is still locked (a second descriptor of the same process would conflict with it).
        let mut held = HELD.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let _ = self.file.set_len(0);
        let _ = self.file.unlock();
        held.retain(|(p, w)| p != &self.root && w.strong_count() > 0);
    }
}

impl StoreLock {
    /// Takes the write lock of the existing store at `root` (a folder with a manifest); a folder that is not a
    /// store is refused and left untouched.
    pub fn acquire(root: impl AsRef<Path>, on_busy: OnBusy<'_>) -> Result<StoreLock> {
        let root = root.as_ref();
        if !root.join(MANIFEST_FILE).exists() && !root.join(LOCK_FILE).exists() {
            return Err(StoreError::Manifest {
                path: root.join(MANIFEST_FILE),
                message: "no manifest: this folder is not a dlc store (run `dlc ingest` first)".into(),
            });
        }
        Self::lock(root, on_busy, false)
    }

    /// Takes the write lock of the store at `root`, creating the folder if needed.
    pub fn acquire_creating(root: impl AsRef<Path>, on_busy: OnBusy<'_>) -> Result<StoreLock> {
        let root = root.as_ref();
        fs::create_dir_all(root).map_err(io("create store directory", root))?;
        Self::lock(root, on_busy, true)
    }

    /// The store folder (canonical path).
    pub fn root(&self) -> &Path {
        &self.held.root
    }

    /// True when this process holds the write lock of the store at `root`.
    pub fn is_held(root: &Path) -> bool {
        let Ok(canon) = root.canonicalize() else { return false };
        let held = HELD.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        held.iter().any(|(p, w)| p == &canon && w.strong_count() > 0)
    }

    fn lock(root: &Path, on_busy: OnBusy<'_>, create: bool) -> Result<StoreLock> {
        // Held across the wait: threads of this process asking for the same store wait for the same lock.
        let mut held = HELD.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        loop {
            let canon = root.canonicalize().map_err(io("resolve store directory", root))?;
            if let Some(h) = held.iter().find(|(p, _)| p == &canon).and_then(|(_, w)| w.upgrade()) {
                return Ok(StoreLock { held: h });
            }
            let (file, path) = Self::lock_file(root, &canon, on_busy)?;
            // The lock is only ours if the path still names the file we locked: a writer that failed on a
            // store it had just created removes the folder (and its lock file) before it releases the lock,
            // so a waiter may wake up holding a lock on a file that no longer exists.
            if same_file(&file, &path) {
                let h = Arc::new(Held { root: canon.clone(), file });
                held.retain(|(_, w)| w.strong_count() > 0);
                held.push((canon, Arc::downgrade(&h)));
                return Ok(StoreLock { held: h });
            }
            drop(file);
            if !create {
                return Err(StoreError::Manifest {
                    path: root.join(MANIFEST_FILE),
                    message: "the store was removed while waiting for its lock".into(),
                });
            }
            fs::create_dir_all(root).map_err(io("create store directory", root))?;
        }
    }

    /// Opens and locks `<canon>/.lock` (failing or waiting as `on_busy` says) and writes this process into it.
    fn lock_file(root: &Path, canon: &Path, on_busy: OnBusy<'_>) -> Result<(File, PathBuf)> {
        let path = canon.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io("open lock file", &path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                let mut holder = Holder::read(&mut file);
                // The holder writes itself in just after taking the lock (and empties the file just before
                // releasing it): give it a moment to be named, and take the lock if it is released meanwhile.
                let mut free = false;
                for _ in 0..20 {
                    if holder.pid.is_some() {
                        break;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(10));
                    if file.try_lock().is_ok() {
                        free = true;
                        break;
                    }
                    holder = Holder::read(&mut file);
                }
                match on_busy {
                    _ if free => {}
                    OnBusy::Fail => {
                        return Err(StoreError::Busy {
                            store: root.to_path_buf(),
                            holder: holder.describe(),
                        });
                    }
                    OnBusy::Wait(say) => {
                        say(&format!(
                            "store {} is being written by {}; waiting for it to finish",
                            root.display(),
                            holder.describe()
                        ));
                        file.lock().map_err(io("lock", &path))?;
                    }
                }
            }
            Err(fs::TryLockError::Error(e)) => return Err(StoreError::Io { op: "lock", path, source: e }),
        }
        Holder::me().write(&mut file).map_err(io("write lock file", &path))?;
        Ok((file, path))
    }
}

/// True when `path` names the open `file` (same device and inode).
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Who holds a lock, as written into the lock file.
#[derive(Debug, Default, PartialEq)]
struct Holder {
    pid: Option<u32>,
    started: Option<String>,
    command: Option<String>,
}

impl Holder {
    fn me() -> Holder {
        let command: Vec<String> = std::env::args().collect();
        Holder {
            pid: Some(std::process::id()),
            started: Some(utc_now()),
            command: Some(command.join(" ").replace('\n', " ")),
        }
    }

    fn read(file: &mut File) -> Holder {
        let mut text = String::new();
        if file.seek(SeekFrom::Start(0)).is_err() || file.read_to_string(&mut text).is_err() {
            return Holder::default();
        }
        Holder::parse(&text)
    }

    fn parse(text: &str) -> Holder {
        let mut h = Holder::default();
        for line in text.lines() {
            if let Some(v) = line.strip_prefix("pid ") {
                h.pid = v.trim().parse().ok();
            } else if let Some(v) = line.strip_prefix("started ") {
                h.started = Some(v.trim().to_string());
            } else if let Some(v) = line.strip_prefix("command ") {
                h.command = Some(v.trim().chars().take(200).collect());
            }
        }
        h
    }

    fn write(&self, file: &mut File) -> std::io::Result<()> {
        file.set_len(0)?;
        file.seek(SeekFrom::Start(0))?;
        let mut text = String::new();
        if let Some(p) = self.pid {
            text.push_str(&format!("pid {p}\n"));
        }
        if let Some(s) = &self.started {
            text.push_str(&format!("started {s}\n"));
        }
        if let Some(c) = &self.command {
            text.push_str(&format!("command {c}\n"));
        }
        file.write_all(text.as_bytes())?;
        file.flush()
    }

    /// `process N (started T: cmd)`, or what is known of it.
    fn describe(&self) -> String {
        let pid = self.pid.map_or_else(|| "another process".to_string(), |p| format!("process {p}"));
        match (&self.started, &self.command) {
            (Some(s), Some(c)) => format!("{pid} (started {s}: `{c}`)"),
            (Some(s), None) => format!("{pid} (started {s})"),
            _ => format!("{pid} (that has just started)"),
        }
    }
}

/// The current time as `YYYY-MM-DD HH:MM:SS UTC`.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    format_utc(secs)
}

/// Formats seconds since the Unix epoch as `YYYY-MM-DD HH:MM:SS UTC` (proleptic Gregorian calendar).
fn format_utc(secs: u64) -> String {
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Days to civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    /// Env var that turns [`child_holds_lock`] into a lock holder (the test binary re-executes itself).
    const CHILD_ENV: &str = "DLC_STORE_LOCK_CHILD";

    /// Not a test of its own: run as a child process by the tests below, it takes the lock of the store named
    /// in `DLC_STORE_LOCK_CHILD`, says so on stdout and sleeps until killed.
    #[test]
    #[ignore = "helper process of the lock tests"]
    fn child_holds_lock() {
        let Ok(root) = std::env::var(CHILD_ENV) else { return };
        let _lock = StoreLock::acquire_creating(&root, OnBusy::Fail).unwrap();
        println!("locked");
        std::thread::sleep(Duration::from_secs(120));
    }

    fn spawn_holder(root: &Path) -> std::process::Child {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "lock::tests::child_holds_lock",
                "--ignored",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_ENV, root)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        // Wait for "locked" on its stdout.
        let mut out = child.stdout.take().unwrap();
        let mut seen = Vec::new();
        let t0 = Instant::now();
        let mut buf = [0u8; 256];
        while !String::from_utf8_lossy(&seen).contains("locked") {
            let n = out.read(&mut buf).unwrap();
            assert!(n > 0 && t0.elapsed() < Duration::from_secs(60), "child ended: {seen:?}");
            seen.extend_from_slice(&buf[..n]);
        }
        child
    }

    #[test]
    fn a_holder_that_has_not_named_itself_yet_is_waited_for_briefly() {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir_all(dir.path()).unwrap();
        // Another open file description locks the (empty) lock file, as a writer does just before it writes
        // its pid, and releases it 10 ms later (the acquire waits up to 200 ms for a name): the acquire takes
        // the lock instead of reporting it busy.
        let path = dir.path().join(LOCK_FILE);
        let other =
            OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).unwrap();
        other.try_lock().unwrap();
        let releaser = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(10));
            other.unlock().unwrap();
        });
        let lock = StoreLock::acquire_creating(dir.path(), OnBusy::Fail).unwrap();
        releaser.join().unwrap();
        drop(lock);
        // An unnamed holder that stays: reported busy after the short wait, as "another process".
        let other =
            OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).unwrap();
        other.try_lock().unwrap();
        let t0 = Instant::now();
        let err = StoreLock::acquire_creating(dir.path(), OnBusy::Fail).unwrap_err().to_string();
        assert!(t0.elapsed() >= Duration::from_millis(150) && t0.elapsed() < Duration::from_secs(5), "{err}");
        assert!(err.contains("is being written by another process (that has just started)"), "{err}");
        other.unlock().unwrap();
    }

    #[test]
    fn a_second_process_fails_at_once_naming_the_holder_and_a_killed_holder_frees_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        let mut child = spawn_holder(dir.path());
        let t0 = Instant::now();
        let err = StoreLock::acquire_creating(dir.path(), OnBusy::Fail).unwrap_err().to_string();
        assert!(t0.elapsed() < Duration::from_secs(5), "failed at once");
        let want = format!("is being written by process {} (started 20", child.id());
        assert!(err.contains(&want) && err.contains("child_holds_lock"), "{err}");
        // SIGKILL: the kernel releases the lock; the next writer takes it without waiting.
        child.kill().unwrap();
        child.wait().unwrap();
        let lock = StoreLock::acquire_creating(dir.path(), OnBusy::Fail).unwrap();
        let text = fs::read_to_string(dir.path().join(LOCK_FILE)).unwrap();
        assert_eq!(Holder::parse(&text).pid, Some(std::process::id()), "{text}");
        drop(lock);
        assert!(!StoreLock::is_held(dir.path()));
    }

    #[test]
    fn waiting_says_who_holds_the_lock_and_returns_when_it_is_released() {
        let dir = tempfile::tempdir().unwrap();
        let mut child = spawn_holder(dir.path());
        let pid = child.id();
        let killer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(500));
            child.kill().unwrap();
            child.wait().unwrap();
        });
        let said = Mutex::new(Vec::new());
        let say = |m: &str| said.lock().unwrap().push(m.to_string());
        let t0 = Instant::now();
        let _lock = StoreLock::acquire_creating(dir.path(), OnBusy::Wait(&say)).unwrap();
        assert!(t0.elapsed() >= Duration::from_millis(400), "waited for the holder");
        killer.join().unwrap();
        let said = said.into_inner().unwrap();
        assert_eq!(said.len(), 1, "{said:?}");
        assert!(said[0].contains(&format!("process {pid}")) && said[0].contains("waiting"), "{said:?}");
    }

    #[test]
    fn the_lock_is_shared_within_a_process_and_released_with_the_last_guard() {
        let dir = tempfile::tempdir().unwrap();
        let a = StoreLock::acquire_creating(dir.path(), OnBusy::Fail).unwrap();
        // A second acquisition in the same process (another descriptor would conflict with the first).
        let b = StoreLock::acquire(dir.path(), OnBusy::Fail).unwrap();
        assert!(StoreLock::is_held(dir.path()));
        drop(a);
        assert!(StoreLock::is_held(dir.path()), "b still holds it");
        drop(b);
        assert!(!StoreLock::is_held(dir.path()));
        // Released for real: a fresh descriptor can lock the file.
        let f = File::options().read(true).write(true).open(dir.path().join(LOCK_FILE)).unwrap();
        f.try_lock().unwrap();
    }

    #[test]
    fn a_folder_that_is_not_a_store_is_not_locked_or_touched() {
        let dir = tempfile::tempdir().unwrap();
        let err = StoreLock::acquire(dir.path(), OnBusy::Fail).unwrap_err().to_string();
        assert!(err.contains("not a dlc store"), "{err}");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn utc_dates_are_civil_dates() {
        assert_eq!(format_utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(format_utc(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(format_utc(1_798_761_599), "2026-12-31 23:59:59 UTC");
    }
}
