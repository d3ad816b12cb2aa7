//! The store manifest: which files make up each table's partitions, and the atomic commit that changes it.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, StoreError, io};

/// Name of the manifest file at the store root.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Folder (under the store root) where files are written before they are committed.
pub const TMP_DIR: &str = ".tmp";
/// Version of the manifest layout.
pub const FORMAT_VERSION: u32 = 1;

/// One partition of a table (for per-recording tables, one recording).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Partition {
    /// Files of the partition, relative to the store root, in row order.
    pub files: Vec<String>,
    /// Number of rows over all files.
    pub rows: u64,
    /// Generation number of the commit that wrote these files.
    pub generation: u64,
    /// Content hashes of the inputs this partition was computed from (name → hash), used to skip unchanged work.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// Free-form facts about the partition (counts, warnings, parameters), recorded for reports.
    #[serde(default)]
    pub info: serde_json::Value,
}

/// All partitions of one table.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct TableManifest {
    /// Partitions by key (e.g. `"01"` for recording 1), sorted.
    pub partitions: BTreeMap<String, Partition>,
}

/// The whole manifest.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// Layout version.
    pub format_version: u32,
    /// Next generation number to hand out.
    pub next_generation: u64,
    /// Tables by name.
    pub tables: BTreeMap<String, TableManifest>,
}

impl Default for Manifest {
    fn default() -> Self {
        Self { format_version: FORMAT_VERSION, next_generation: 1, tables: BTreeMap::new() }
    }
}

/// A partition to commit: files already written under the store's tmp folder.
#[derive(Debug, Clone)]
pub struct PartitionCommit {
    /// Table name (also its folder).
    pub table: String,
    /// Partition key.
    pub key: String,
    /// Files written under [`Store::tmp_dir`], in row order.
    pub tmp_files: Vec<PathBuf>,
    /// Rows over all files.
    pub rows: u64,
    /// Input hashes.
    pub inputs: BTreeMap<String, String>,
    /// Free-form facts.
    pub info: serde_json::Value,
}

/// An open store directory.
#[derive(Debug)]
pub struct Store {
    root: PathBuf,
    manifest: Manifest,
}

impl Store {
    /// Opens (creating if needed) a store for writing, and removes files left by an interrupted run.
    pub fn open(root: impl AsRef<Path>) -> Result<Store> {
        let root = root.as_ref().to_path_buf();
        fs::create_dir_all(&root).map_err(io("create store directory", &root))?;
        let store = Self::read_manifest(root)?;
        store.remove_unreferenced()?;
        fs::create_dir_all(store.tmp_dir()).map_err(io("create", store.tmp_dir()))?;
        Ok(store)
    }

    /// Opens an existing store read-only (no clean-up); errors if there is no manifest.
    pub fn open_read(root: impl AsRef<Path>) -> Result<Store> {
        let root = root.as_ref().to_path_buf();
        let path = root.join(MANIFEST_FILE);
        if !path.exists() {
            return Err(StoreError::Manifest {
                path,
                message: "no manifest: this folder is not a dlc store (run `dlc ingest` first)".into(),
            });
        }
        Self::read_manifest(root)
    }

    fn read_manifest(root: PathBuf) -> Result<Store> {
        let path = root.join(MANIFEST_FILE);
        let manifest = match fs::read(&path) {
            Ok(bytes) => serde_json::from_slice::<Manifest>(&bytes)
                .map_err(|e| StoreError::Manifest { path: path.clone(), message: e.to_string() })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Manifest::default(),
            Err(e) => return Err(StoreError::Io { op: "read", path, source: e }),
        };
        if manifest.format_version != FORMAT_VERSION {
            return Err(StoreError::Manifest {
                path,
                message: format!(
                    "format version {} is not supported (expected {FORMAT_VERSION})",
                    manifest.format_version
                ),
            });
        }
        Ok(Store { root, manifest })
    }

    /// The store directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where writers put files before [`Store::commit`].
    pub fn tmp_dir(&self) -> PathBuf {
        self.root.join(TMP_DIR)
    }

    /// The current manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// A table's manifest, if the table exists.
    pub fn table(&self, table: &str) -> Option<&TableManifest> {
        self.manifest.tables.get(table)
    }

    /// A partition, if present.
    pub fn partition(&self, table: &str, key: &str) -> Option<&Partition> {
        self.table(table).and_then(|t| t.partitions.get(key))
    }

    /// Names of the tables present (non-empty), sorted.
    pub fn table_names(&self) -> Vec<String> {
        self.manifest
            .tables
            .iter()
            .filter(|(_, t)| !t.partitions.is_empty())
            .map(|(n, _)| n.clone())
            .collect()
    }

    /// Absolute paths of every file of a table, partitions in key order, files in row order.
    pub fn table_files(&self, table: &str) -> Result<Vec<PathBuf>> {
        let t = self.table(table).ok_or_else(|| StoreError::NoSuchTable {
            store: self.root.clone(),
            table: table.to_string(),
            present: self.table_names().join(", "),
        })?;
        Ok(t.partitions.values().flat_map(|p| p.files.iter().map(|f| self.root.join(f))).collect())
    }

    /// Absolute paths of one partition's files.
    pub fn partition_files(&self, table: &str, key: &str) -> Option<Vec<PathBuf>> {
        self.partition(table, key).map(|p| p.files.iter().map(|f| self.root.join(f)).collect())
    }

    /// A fresh temporary file path under the tmp folder (unique within this process).
    pub fn tmp_path(&self, stem: &str) -> PathBuf {
        tmp_file(&self.root, stem)
    }

    /// Atomically publishes partitions: renames their files into place under a new generation and replaces the
    /// manifest. Replaced files of older generations are deleted afterwards.
    pub fn commit(&mut self, commits: Vec<PartitionCommit>) -> Result<()> {
        self.commit_replacing(&[], commits)
    }

    /// Like [`Store::commit`], but the tables named in `replace` lose every partition not in `commits`, in
    /// the same manifest write (a table is rewritten as a whole or not at all).
    pub fn commit_replacing(&mut self, replace: &[&str], commits: Vec<PartitionCommit>) -> Result<()> {
        let mut keys = std::collections::BTreeSet::new();
        for c in &commits {
            if !keys.insert((c.table.as_str(), c.key.as_str())) {
                return Err(StoreError::Manifest {
                    path: self.root.join(MANIFEST_FILE),
                    message: format!("one commit writes partition `{}` of `{}` twice", c.key, c.table),
                });
            }
        }
        let generation = self.manifest.next_generation;
        let mut next = self.manifest.clone();
        next.next_generation += 1;
        let mut replaced = Vec::new();
        for t in replace {
            if let Some(old) = next.tables.remove(*t) {
                replaced.extend(old.partitions.into_values().flat_map(|p| p.files));
            }
        }
        for c in commits {
            let dir = self.root.join(&c.table);
            fs::create_dir_all(&dir).map_err(io("create table directory", &dir))?;
            let mut files = Vec::with_capacity(c.tmp_files.len());
            for (i, tmp) in c.tmp_files.iter().enumerate() {
                let rel = format!("{}/{}.g{generation}.part-{i:04}.parquet", c.table, c.key);
                let dest = self.root.join(&rel);
                fs::rename(tmp, &dest).map_err(io("rename into store", tmp))?;
                files.push(rel);
            }
            let table = next.tables.entry(c.table.clone()).or_default();
            let part = Partition { files, rows: c.rows, generation, inputs: c.inputs, info: c.info };
            if let Some(old) = table.partitions.insert(c.key, part) {
                replaced.extend(old.files);
            }
        }
        self.write_manifest(&next)?;
        self.manifest = next;
        for rel in replaced {
            // The manifest no longer names these files; a failure here only leaves garbage for the next open.
            let _ = fs::remove_file(self.root.join(rel));
        }
        Ok(())
    }

    /// Removes a whole table from the manifest (its files are deleted after the manifest is replaced).
    pub fn drop_table(&mut self, table: &str) -> Result<()> {
        let mut next = self.manifest.clone();
        let Some(old) = next.tables.remove(table) else { return Ok(()) };
        next.next_generation += 1;
        self.write_manifest(&next)?;
        self.manifest = next;
        for p in old.partitions.values() {
            for f in &p.files {
                let _ = fs::remove_file(self.root.join(f));
            }
        }
        Ok(())
    }

    fn write_manifest(&self, manifest: &Manifest) -> Result<()> {
        let path = self.root.join(MANIFEST_FILE);
        let tmp = self.root.join(format!("{MANIFEST_FILE}.{}.tmp", std::process::id()));
        let bytes = serde_json::to_vec_pretty(manifest)
            .map_err(|e| StoreError::Manifest { path: path.clone(), message: e.to_string() })?;
        write_durable(&tmp, &bytes)?;
        fs::rename(&tmp, &path).map_err(io("rename manifest", &tmp))?;
        Ok(())
    }

    /// Deletes the tmp folder's leftovers and table files the manifest does not name.
    fn remove_unreferenced(&self) -> Result<()> {
        let tmp = self.tmp_dir();
        if tmp.exists() {
            fs::remove_dir_all(&tmp).map_err(io("clean", &tmp))?;
        }
        for (name, table) in &self.manifest.tables {
            let dir = self.root.join(name);
            let Ok(entries) = fs::read_dir(&dir) else { continue };
            let keep: std::collections::HashSet<&str> =
                table.partitions.values().flat_map(|p| p.files.iter().map(String::as_str)).collect();
            for entry in entries.flatten() {
                let rel = format!("{name}/{}", entry.file_name().to_string_lossy());
                if rel.ends_with(".parquet") && !keep.contains(rel.as_str()) {
                    let _ = fs::remove_file(entry.path());
                }
            }
        }
        // Stale manifest temporaries from killed runs.
        if let Ok(entries) = fs::read_dir(&self.root) {
            for entry in entries.flatten() {
                let n = entry.file_name().to_string_lossy().to_string();
                if n.starts_with(MANIFEST_FILE) && n.ends_with(".tmp") {
                    let _ = fs::remove_file(entry.path());
                }
            }
        }
        Ok(())
    }
}

/// A fresh temporary file path under the tmp folder of the store at `root` (unique within this process).
pub fn tmp_file(root: &Path, stem: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    root.join(TMP_DIR).join(format!("{stem}.{}.{n}.tmp", std::process::id()))
}

/// Writes `bytes` to `path` and flushes them to disk.
pub fn write_durable(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut f = fs::File::create(path).map_err(io("create", path))?;
    f.write_all(bytes).map_err(io("write", path))?;
    f.sync_all().map_err(io("sync", path))?;
    Ok(())
}

/// Writes a whole file atomically: a temporary sibling, sync, then a rename ([`dlc_core::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(dlc_core::write_atomic(path, bytes)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn commit_file(store: &Store, table: &str, key: &str, content: &[u8]) -> PartitionCommit {
        let tmp = store.tmp_path(key);
        fs::write(&tmp, content).unwrap();
        PartitionCommit {
            table: table.into(),
            key: key.into(),
            tmp_files: vec![tmp],
            rows: 1,
            inputs: BTreeMap::new(),
            info: serde_json::Value::Null,
        }
    }

    #[test]
    fn commit_replaces_partition_and_removes_old_files() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::open(dir.path()).unwrap();
        let c = commit_file(&s, "t", "01", b"one");
        s.commit(vec![c]).unwrap();
        let first = s.partition_files("t", "01").unwrap();
        assert_eq!(fs::read(&first[0]).unwrap(), b"one");
        let c = commit_file(&s, "t", "01", b"two");
        s.commit(vec![c]).unwrap();
        let second = s.partition_files("t", "01").unwrap();
        assert_ne!(first, second);
        assert!(!first[0].exists(), "old generation deleted");
        assert_eq!(fs::read(&second[0]).unwrap(), b"two");
        // Reopen: manifest round-trips.
        let s2 = Store::open_read(dir.path()).unwrap();
        assert_eq!(s2.manifest(), s.manifest());
    }

    #[test]
    fn commit_replacing_drops_stale_partitions_in_the_same_write() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::open(dir.path()).unwrap();
        let (a, b) = (commit_file(&s, "p", "a", b"a"), commit_file(&s, "p", "b", b"b"));
        let keep = commit_file(&s, "other", "01", b"o");
        s.commit(vec![a, b, keep]).unwrap();
        let old_b = s.partition_files("p", "b").unwrap();
        let a2 = commit_file(&s, "p", "a", b"a2");
        s.commit_replacing(&["p"], vec![a2]).unwrap();
        let keys: Vec<_> = s.table("p").unwrap().partitions.keys().cloned().collect();
        assert_eq!(keys, ["a"]);
        assert!(!old_b[0].exists(), "stale partition's file deleted");
        assert!(s.partition("other", "01").is_some(), "other tables untouched");
        assert_eq!(Store::open_read(dir.path()).unwrap().manifest(), s.manifest());
    }

    #[test]
    fn a_commit_naming_a_partition_twice_is_refused_and_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::open(dir.path()).unwrap();
        let (a, b) = (commit_file(&s, "p", "a", b"1"), commit_file(&s, "p", "a", b"2"));
        let err = s.commit(vec![a, b]).unwrap_err().to_string();
        assert!(err.contains("twice"), "{err}");
        assert!(s.table("p").is_none());
    }

    #[test]
    fn uncommitted_files_are_ignored_and_cleaned() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::open(dir.path()).unwrap();
        let c = commit_file(&s, "t", "01", b"one");
        s.commit(vec![c]).unwrap();
        // Simulate a run killed after renaming a file but before replacing the manifest.
        let orphan = dir.path().join("t/01.g99.part-0000.parquet");
        fs::write(&orphan, b"half").unwrap();
        let leftover = s.tmp_path("x");
        fs::write(&leftover, b"partial").unwrap();
        let s = Store::open(dir.path()).unwrap();
        assert!(!orphan.exists());
        assert!(!leftover.exists());
        let files = s.table_files("t").unwrap();
        assert_eq!(files.len(), 1);
        assert_eq!(fs::read(&files[0]).unwrap(), b"one");
    }

    #[test]
    fn missing_table_names_present_ones() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::open(dir.path()).unwrap();
        let c = commit_file(&s, "tracks", "01", b"x");
        s.commit(vec![c]).unwrap();
        let err = s.table_files("events").unwrap_err().to_string();
        assert!(err.contains("events") && err.contains("tracks"), "{err}");
    }
}
