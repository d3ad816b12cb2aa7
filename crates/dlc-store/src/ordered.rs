//! Commits of work items done side by side, made in the items' order whichever finishes first.
//!
//! Each [`Store::commit`] takes the store's next generation number, which names the committed files and is
//! recorded in the manifest and in later stages' lineage. A stage that commits a partition as soon as a
//! worker finishes it therefore numbers its partitions by the workers' timing: the same inputs give a store
//! with the same contents under other names. [`OrderedCommits`] keeps the numbering to the items' order: a
//! worker hands in its item's partitions (or none) when it is done, and whoever hands in the item that is due
//! commits it and every later one already waiting, each in a commit of its own. No worker waits for another
//! item to be finished, only for commits in progress, so the items are still worked on side by side. After a
//! failed commit none is made any more: the partitions not committed have their temporary files removed (on
//! [`OrderedCommits::finish`], or when it is dropped without it, e.g. on a panic).

use std::collections::BTreeMap;
use std::sync::Mutex;

use crate::error::{Result, StoreError};
use crate::manifest::{PartitionCommit, Store};

/// Commits handed in by index and made in index order; see the module documentation.
pub struct OrderedCommits<'a> {
    store: &'a Mutex<Store>,
    queue: Mutex<Queue>,
}

#[derive(Default)]
struct Queue {
    /// The index of the next item to commit.
    next: usize,
    /// Handed in, waiting for the items before them.
    waiting: BTreeMap<usize, Vec<PartitionCommit>>,
    /// The first commit that failed; nothing is committed after it.
    failed: Option<StoreError>,
}

impl<'a> OrderedCommits<'a> {
    /// Commits into `store`, starting at item 0.
    pub fn new(store: &'a Mutex<Store>) -> OrderedCommits<'a> {
        OrderedCommits { store, queue: Mutex::new(Queue::default()) }
    }

    /// Hands in item `index`'s partitions (empty when it has nothing to commit: unchanged, or failed), once
    /// per item, and commits every item whose turn has come. Fails with [`StoreError::EarlierCommitFailed`]
    /// once any commit has failed; the commits that will not be made have their temporary files removed.
    pub fn hand_in(&self, index: usize, partitions: Vec<PartitionCommit>) -> Result<()> {
        let Ok(mut q) = self.queue.lock() else {
            remove_files(&partitions);
            return Err(StoreError::EarlierCommitFailed);
        };
        debug_assert!(index >= q.next && !q.waiting.contains_key(&index), "item {index} handed in twice");
        q.waiting.insert(index, partitions);
        loop {
            let next = q.next;
            let Some(due) = q.waiting.remove(&next) else {
                break;
            };
            q.next += 1;
            if due.is_empty() {
                continue;
            }
            if q.failed.is_some() {
                remove_files(&due);
                continue;
            }
            // A failed commit leaves its temporary files behind (those it renamed are the store's to clean up
            // on its next open): remove them.
            let files: Vec<_> = due.iter().flat_map(|p| p.tmp_files.clone()).collect();
            let done = match self.store.lock() {
                Ok(mut s) => s.commit(due),
                Err(_) => Err(StoreError::Poisoned),
            };
            if let Err(e) = done {
                remove_paths(&files);
                q.failed = Some(e);
            }
        }
        if q.failed.is_some() { Err(StoreError::EarlierCommitFailed) } else { Ok(()) }
    }

    /// [`OrderedCommits::hand_in`] for an item's outcome: its partitions when it succeeded, none when it
    /// failed. Gives back the outcome without its partitions, and the hand-in's own result.
    pub fn hand_in_outcome<T, E>(
        &self,
        index: usize,
        outcome: std::result::Result<(T, Vec<PartitionCommit>), E>,
    ) -> (std::result::Result<T, E>, Result<()>) {
        match outcome {
            Ok((value, partitions)) => (Ok(value), self.hand_in(index, partitions)),
            Err(e) => (Err(e), self.hand_in(index, Vec::new())),
        }
    }

    /// Whether a commit has failed (work not yet started may be skipped: it would not be committed).
    pub fn has_failed(&self) -> bool {
        self.queue.lock().map_or(true, |q| q.failed.is_some())
    }

    /// Ends the run: the first failed commit's error, if any. Items still waiting (an earlier item was never
    /// handed in) are not committed; their temporary files are removed when the queue is dropped.
    pub fn finish(self) -> Result<()> {
        let mut q = self.queue.into_inner().map_err(|_| StoreError::EarlierCommitFailed)?;
        q.failed.take().map_or(Ok(()), Err)
    }
}

impl Drop for Queue {
    fn drop(&mut self) {
        for partitions in self.waiting.values() {
            remove_files(partitions);
        }
    }
}

fn remove_files(partitions: &[PartitionCommit]) {
    remove_paths(partitions.iter().flat_map(|p| &p.tmp_files));
}

fn remove_paths<'p>(paths: impl IntoIterator<Item = &'p std::path::PathBuf>) {
    for f in paths {
        let _ = std::fs::remove_file(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn partition(store: &Store, key: &str) -> PartitionCommit {
        crate::manifest::tests::commit_file(store, "t", key, key.as_bytes())
    }

    #[test]
    fn items_handed_in_out_of_order_are_committed_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let store = Mutex::new(Store::open(dir.path()).unwrap());
        let parts: Vec<PartitionCommit> = {
            let s = store.lock().unwrap();
            ["a", "b", "c", "d"].iter().map(|k| partition(&s, k)).collect()
        };
        let mut parts = parts.into_iter();
        let (a, b, c, d) = (parts.next(), parts.next(), parts.next(), parts.next());
        let commits = OrderedCommits::new(&store);
        // Item 1 failed, so it has nothing to commit; 3 and 2 finish before 0.
        commits.hand_in(3, d.into_iter().collect()).unwrap();
        commits.hand_in(2, c.into_iter().collect()).unwrap();
        let (failed, handed) = commits.hand_in_outcome::<(), _>(1, Err("item 1 failed"));
        assert_eq!((failed, handed.is_ok()), (Err("item 1 failed"), true));
        assert!(store.lock().unwrap().partition("t", "c").is_none(), "nothing before item 0 is committed");
        commits.hand_in(0, a.into_iter().chain(b).collect()).unwrap();
        commits.finish().unwrap();
        let s = store.lock().unwrap();
        let g = |k: &str| s.partition("t", k).map(|p| p.generation);
        assert_eq!((g("a"), g("b"), g("c"), g("d")), (Some(1), Some(1), Some(2), Some(3)));
    }

    #[test]
    fn after_a_failed_commit_nothing_later_is_committed_and_its_files_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let store = Mutex::new(Store::open(dir.path()).unwrap());
        let (bad, later) = {
            let s = store.lock().unwrap();
            let mut bad = partition(&s, "a");
            bad.tmp_files = vec![dir.path().join("no such file")];
            (bad, partition(&s, "b"))
        };
        let later_file = later.tmp_files[0].clone();
        let commits = OrderedCommits::new(&store);
        commits.hand_in(1, vec![later]).unwrap();
        assert!(matches!(commits.hand_in(0, vec![bad]), Err(StoreError::EarlierCommitFailed)));
        assert!(commits.has_failed());
        let e = commits.finish().unwrap_err();
        assert!(!matches!(e, StoreError::EarlierCommitFailed), "the failed commit's own error: {e}");
        assert!(!later_file.exists(), "the later item's file is removed");
        assert!(store.lock().unwrap().partition("t", "b").is_none());
    }

    #[test]
    fn a_failed_commit_removes_its_own_files_and_items_left_waiting_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let store = Mutex::new(Store::open(dir.path()).unwrap());
        let (mut bad, waiting) = {
            let s = store.lock().unwrap();
            (partition(&s, "a"), partition(&s, "c"))
        };
        // A missing file, then one present: the commit fails at the first and must remove the second.
        let present = bad.tmp_files[0].clone();
        bad.tmp_files.insert(0, dir.path().join("no such file"));
        let waiting_file = waiting.tmp_files[0].clone();
        let commits = OrderedCommits::new(&store);
        assert!(commits.hand_in(0, vec![bad]).is_err());
        assert!(!present.exists(), "the failed commit's own file is removed");
        // Item 1 is never handed in: item 2 waits, and its file goes when the run ends.
        let other = OrderedCommits::new(&store);
        other.hand_in(2, vec![waiting]).unwrap();
        assert!(waiting_file.exists());
        other.finish().unwrap();
        assert!(!waiting_file.exists(), "an item left waiting is removed at the end");
        assert!(commits.finish().is_err());
    }

    #[test]
    fn a_store_poisoned_by_a_panic_commits_nothing_and_removes_the_files() {
        let dir = tempfile::tempdir().unwrap();
        let store = Mutex::new(Store::open(dir.path()).unwrap());
        let p = partition(&store.lock().unwrap(), "a");
        let file = p.tmp_files[0].clone();
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let _held = store.lock().unwrap();
            panic!("a worker panics while it holds the store");
        }));
        assert!(store.is_poisoned());
        let commits = OrderedCommits::new(&store);
        assert!(matches!(commits.hand_in(0, vec![p]), Err(StoreError::EarlierCommitFailed)));
        assert!(matches!(commits.finish(), Err(StoreError::Poisoned)));
        assert!(!file.exists(), "the partition's temporary file is removed");
    }
}
