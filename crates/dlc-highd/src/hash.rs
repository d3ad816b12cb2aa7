//! Content hashes of input files: xxh3-128 over 64 MiB blocks hashed in parallel, combined in block order, so
//! the digest does not depend on the number of threads. Each block is streamed through a 1 MiB buffer, so
//! hashing a file costs no more memory (and no page faults of fresh 64 MiB buffers) whatever its size.
//! [`RangeHasher`] gives the same digest from the buffers of a reader that reads the file anyway, in ranges
//! cut anywhere: the tracks reader's workers hash what they parse instead of the file being read twice (a
//! range re-reads only the rest of a block that runs past its end).

use std::fs::File;
use std::io::Read;
use std::path::Path;

use rayon::prelude::*;
use xxhash_rust::xxh3::{Xxh3Default, xxh3_128, xxh3_128_with_seed};

use crate::error::{Result, io};

const BLOCK: u64 = 64 << 20;
/// Bytes read at a time within a block.
const READ: usize = 1 << 20;

/// Hash of a byte slice in the same block scheme as [`hash_file`].
pub fn hash_bytes(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        // One empty block, as [`hash_file`] reads it.
        return finish(0, &[xxh3_128(b"")]);
    }
    let digests: Vec<u128> = bytes.par_chunks(BLOCK as usize).map(xxh3_128).collect();
    finish(bytes.len() as u64, &digests)
}

/// Hash of a file's content, as `xxh3-128:<hex>`, its blocks hashed in parallel on rayon's pool.
pub fn hash_file(path: &Path) -> Result<String> {
    let len = std::fs::metadata(path).map_err(io("stat", path))?.len();
    let blocks = len.div_ceil(BLOCK).max(1);
    let digests =
        (0..blocks).into_par_iter().map(|b| hash_block(path, len, b)).collect::<Result<Vec<u128>>>()?;
    Ok(finish(len, &digests))
}

/// The digest of block `b` of the file at `path` (`len` bytes).
fn hash_block(path: &Path, len: u64, b: u64) -> Result<u128> {
    let mut h = Xxh3Default::new();
    let start = b * BLOCK;
    read_span(path, start, BLOCK.min(len.saturating_sub(start)), |bytes| h.update(bytes))?;
    Ok(h.digest128())
}

/// Streams `n` bytes of the file at `path` from `start` through a buffer of at most [`READ`] bytes, handing
/// each piece to `on`; a file that ends first (it became shorter since its length was taken) is an error.
fn read_span(path: &Path, start: u64, n: u64, mut on: impl FnMut(&[u8])) -> Result<()> {
    use std::io::{Seek, SeekFrom};
    let mut f = File::open(path).map_err(io("open", path))?;
    f.seek(SeekFrom::Start(start)).map_err(io("seek", path))?;
    let mut r = f.take(n);
    let mut buf = vec![0u8; READ.min(n.max(1) as usize)];
    let mut total = 0;
    loop {
        match r.read(&mut buf) {
            Ok(0) if total == n => return Ok(()),
            Ok(0) => {
                return Err(io("read", path)(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    "the file became shorter while it was read",
                )));
            }
            Ok(k) => {
                on(&buf[..k]);
                total += k as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(io("read", path)(e)),
        }
    }
}

/// The digests of the blocks that start inside one byte range of a file, fed with the range's bytes in order
/// as its reader reads them ([`RangeHasher::feed`]). A block that runs past the range's end is completed from
/// the file in [`RangeHasher::finish`] (at most one block per range is read again); bytes of the range that
/// belong to a block started in an earlier range are skipped, that range's hasher reads them. The digests of
/// all ranges, in range order, are the file's blocks in order: [`combine`] turns them into [`hash_file`]'s
/// digest.
pub(crate) struct RangeHasher {
    block: u64,
    /// Owned bytes: from the first owned block's start to the end of the last one (or of the file).
    own_end: u64,
    /// Next owned byte to hash.
    pos: u64,
    /// Blocks owned.
    blocks: usize,
    /// Bytes were fed after a gap.
    gap: bool,
    state: Xxh3Default,
    digests: Vec<u128>,
}

impl RangeHasher {
    /// The hasher of the range `[start, end)` of a file of `len` bytes; `first` for the first range, which
    /// also owns the bytes before it (a header, fed before the range's bytes).
    pub(crate) fn new(len: u64, start: u64, end: u64, first: bool) -> RangeHasher {
        Self::with_block(BLOCK, len, start, end, first)
    }

    fn with_block(block: u64, len: u64, start: u64, end: u64, first: bool) -> RangeHasher {
        let lo = if first { 0 } else { start };
        let first_block = lo.div_ceil(block);
        // Blocks whose start is below `end`; the last range of a file always owns the file's last block, and
        // an empty file has one (empty) block, owned by its first range.
        let end_block = if end >= len { len.div_ceil(block).max(1) } else { end.div_ceil(block) };
        let blocks = end_block.saturating_sub(first_block);
        let (pos, own_end) =
            if blocks > 0 { (first_block * block, (end_block * block).min(len)) } else { (0, 0) };
        RangeHasher {
            block,
            own_end,
            pos,
            blocks: blocks as usize,
            gap: false,
            state: Xxh3Default::new(),
            digests: Vec::with_capacity(blocks as usize),
        }
    }

    /// Hashes what of `bytes` (the file's bytes at `offset`, the next the range's reader got) it owns. They
    /// must follow what was fed before without a gap (the first range is fed its header first); a gap is a
    /// bug of the caller, reported by [`RangeHasher::finish`].
    pub(crate) fn feed(&mut self, offset: u64, bytes: &[u8]) {
        let end = offset + bytes.len() as u64;
        let from = self.pos.max(offset);
        let to = self.own_end.min(end);
        if from >= to {
            return;
        }
        if offset > self.pos {
            self.gap = true;
            return;
        }
        self.absorb(&bytes[(from - offset) as usize..(to - offset) as usize]);
    }

    /// Hashes owned bytes at `self.pos`, closing each block at its end.
    fn absorb(&mut self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            let block_end = ((self.pos / self.block + 1) * self.block).min(self.own_end);
            let n = ((block_end - self.pos) as usize).min(bytes.len());
            self.state.update(&bytes[..n]);
            self.pos += n as u64;
            bytes = &bytes[n..];
            if self.pos == block_end {
                self.close_block();
            }
        }
    }

    fn close_block(&mut self) {
        self.digests.push(self.state.digest128());
        self.state.reset();
    }

    /// Reads from the file the rest of a block running past the range, and returns the owned blocks'
    /// digests in order.
    pub(crate) fn finish(mut self, path: &Path) -> Result<Vec<u128>> {
        if self.gap {
            return Err(io("hash", path)(std::io::Error::other("bytes were hashed out of order (a bug)")));
        }
        if self.pos < self.own_end {
            read_span(path, self.pos, self.own_end - self.pos, |bytes| self.absorb(bytes))?;
        }
        if self.digests.len() < self.blocks {
            // The one (empty) block of an empty file.
            self.close_block();
        }
        Ok(self.digests)
    }
}

/// [`hash_file`]'s digest of a file of `len` bytes from its blocks' digests in order (all [`RangeHasher`]s'
/// digests concatenated in range order).
pub(crate) fn combine(len: u64, digests: &[u128]) -> String {
    finish(len, digests)
}

fn finish(len: u64, digests: &[u128]) -> String {
    let mut bytes = Vec::with_capacity(digests.len() * 16);
    for d in digests {
        bytes.extend_from_slice(&d.to_le_bytes());
    }
    format!("xxh3-128:{:032x}", xxh3_128_with_seed(&bytes, len))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_and_bytes_agree_and_detect_changes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a");
        std::fs::write(&p, b"hello,world\n").unwrap();
        assert_eq!(hash_file(&p).unwrap(), hash_bytes(b"hello,world\n"));
        assert_ne!(hash_bytes(b"hello,world\n"), hash_bytes(b"hello,world!\n"));
    }

    #[test]
    fn a_span_past_the_end_of_the_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("short.csv");
        std::fs::write(&p, b"0123456789").unwrap();
        let mut got = Vec::new();
        read_span(&p, 2, 8, |b| got.extend_from_slice(b)).unwrap();
        assert_eq!(got, b"23456789");
        let err = read_span(&p, 5, 10, |_| {}).unwrap_err().to_string();
        assert!(err.contains("short.csv") && err.contains("shorter"), "{err}");
    }

    #[test]
    fn streamed_blocks_match_the_one_shot_digest_across_block_and_read_boundaries() {
        // A full 64 MiB block and a ragged tail: the streamed reader must give the digest of the slice
        // scheme (which is the one stored in existing stores' inputs), and its 1 MiB reads must not drop or
        // repeat bytes at block ends.
        let n = BLOCK as usize + READ + 12_345;
        let data: Vec<u8> = (0..n).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big");
        std::fs::write(&p, &data).unwrap();
        let expected = {
            let digests: Vec<u128> = data.chunks(BLOCK as usize).map(xxh3_128).collect();
            finish(n as u64, &digests)
        };
        assert_eq!(hash_file(&p).unwrap(), expected);
        assert_eq!(hash_bytes(&data), expected);
        let empty = dir.path().join("empty");
        std::fs::write(&empty, b"").unwrap();
        assert_eq!(hash_file(&empty).unwrap(), finish(0, &[xxh3_128(b"")]));
        assert_eq!(hash_bytes(b""), hash_file(&empty).unwrap());
    }

    /// The digest of `data` in blocks of `block` bytes, computed the obvious way.
    fn naive(data: &[u8], block: u64) -> String {
        let digests: Vec<u128> = if data.is_empty() {
            vec![xxh3_128(b"")]
        } else {
            data.chunks(block as usize).map(xxh3_128).collect()
        };
        finish(data.len() as u64, &digests)
    }

    /// Hashes `data` (written to `path`) as the tracks reader does: `cuts` split `[head, len)` into ranges,
    /// each fed in pieces of `piece` bytes, the first range fed the `head` bytes first.
    fn by_ranges(path: &Path, data: &[u8], block: u64, head: usize, cuts: &[usize], piece: usize) -> String {
        let len = data.len() as u64;
        let mut bounds = vec![head];
        bounds.extend(cuts.iter().copied().filter(|&c| c > head && c < data.len()));
        bounds.sort_unstable();
        bounds.dedup();
        bounds.push(data.len());
        let mut digests = Vec::new();
        for (i, w) in bounds.windows(2).enumerate() {
            let (start, end) = (w[0], w[1]);
            let mut h = RangeHasher::with_block(block, len, start as u64, end as u64, i == 0);
            if i == 0 {
                h.feed(0, &data[..head]);
            }
            let mut at = start;
            while at < end {
                let to = (at + piece).min(end);
                h.feed(at as u64, &data[at..to]);
                at = to;
            }
            digests.extend(h.finish(path).unwrap());
        }
        combine(len, &digests)
    }

    #[test]
    fn ranges_hashed_from_their_readers_buffers_give_the_files_digest() {
        // Small blocks so that ranges start and end inside, at and across block boundaries, ranges shorter
        // than a block own none, and the last block is ragged; the digest must be the one-pass scheme's.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        let mut seed = 0x9e37_79b9_u64;
        let mut next = |m: usize| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % m as u64) as usize
        };
        for case in 0..300 {
            let n = next(200) + usize::from(case % 7 == 0);
            let data: Vec<u8> = (0..n).map(|i| (i * 31 + case) as u8).collect();
            std::fs::write(&p, &data).unwrap();
            let block = [1u64, 3, 7, 16, 64, 1000][case % 6];
            let head = next(n.min(20) + 1);
            let cuts: Vec<usize> = (0..next(6)).map(|_| next(n + 1)).collect();
            let piece = next(40) + 1;
            assert_eq!(
                by_ranges(&p, &data, block, head, &cuts, piece),
                naive(&data, block),
                "n {n} block {block} head {head} cuts {cuts:?} piece {piece}"
            );
        }
        // With the real block size, against the file reader.
        let data = b"h1,h2\n1,2\n3,4\n5,6\n".to_vec();
        std::fs::write(&p, &data).unwrap();
        assert_eq!(by_ranges(&p, &data, BLOCK, 6, &[10, 14], 3), hash_file(&p).unwrap());
    }

    #[test]
    fn a_gap_in_what_a_range_is_fed_is_an_error_not_a_wrong_digest() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"header\nrow\n").unwrap();
        // The first range owns the header but is not fed it.
        let mut h = RangeHasher::with_block(4, 11, 7, 11, true);
        h.feed(7, b"row\n");
        assert!(h.finish(&p).is_err());
    }
}
