//! Commits of work items done side by side, made in the items' order whichever finishes first.
//!
//! Each [`Store::commit`] takes the store's next generation number, which names the committed files and is
//! recorded in the manifest and in later stages' lineage. A stage that commits a partition as soon as a
//! worker finishes it therefore numbers its partitions by the workers' timing: the same inputs give a store
//! with the same contents under other names. [`OrderedCommits`] keeps the numbering to the items' order: a
//! worker hands in its item's partitions (or none) when it is done, and whoever hands in the item that is due
//! commits it and every later one already waiting, each in a commit of its own. Nothing waits on anything but
//! the commit itself, so the items are still worked on side by side.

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
        let mut q = self.queue.lock().map_err(|_| StoreError::EarlierCommitFailed)?;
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
            let done = match self.store.lock() {
                Ok(mut s) => s.commit(due),
                Err(_) => Err(StoreError::EarlierCommitFailed),
            };
            if let Err(e) = done {
                q.failed = Some(e);
            }
        }
        if q.failed.is_some() { Err(StoreError::EarlierCommitFailed) } else { Ok(()) }
    }

    /// Ends the run: the first failed commit's error, if any. Items still waiting (an earlier item was never
    /// handed in) are not committed and their temporary files are removed.
    pub fn finish(self) -> Result<()> {
        let q = self.queue.into_inner().map_err(|_| StoreError::EarlierCommitFailed)?;
        for partitions in q.waiting.values() {
            remove_files(partitions);
        }
        q.failed.map_or(Ok(()), Err)
    }
}

fn remove_files(partitions: &[PartitionCommit]) {
    for f in partitions.iter().flat_map(|p| &p.tmp_files) {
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
        // Item 1 has nothing to commit; 3 and 2 finish before 0.
        commits.hand_in(3, d.into_iter().collect()).unwrap();
        commits.hand_in(2, c.into_iter().collect()).unwrap();
        commits.hand_in(1, Vec::new()).unwrap();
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
        assert!(commits.finish().is_err(), "the failed commit's own error");
        assert!(!later_file.exists(), "the later item's file is removed");
        assert!(store.lock().unwrap().partition("t", "b").is_none());
    }
}
