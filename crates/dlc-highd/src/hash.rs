//! Content hashes of input files: xxh3-128 over 64 MiB blocks hashed in parallel, combined in block order, so
//! the digest does not depend on the number of threads. Each block is streamed through a 1 MiB buffer, so
//! hashing a file costs no more memory (and no page faults of fresh 64 MiB buffers) whatever its size.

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

/// [`hash_file`] on the calling thread alone (the same digest): for a thread of its own that hashes while
/// rayon's workers parse, sharing the cores by the operating system's scheduling.
pub fn hash_file_serial(path: &Path) -> Result<String> {
    let len = std::fs::metadata(path).map_err(io("stat", path))?.len();
    let blocks = len.div_ceil(BLOCK).max(1);
    let digests = (0..blocks).map(|b| hash_block(path, len, b)).collect::<Result<Vec<u128>>>()?;
    Ok(finish(len, &digests))
}

/// The digest of block `b` of the file at `path` (`len` bytes).
fn hash_block(path: &Path, len: u64, b: u64) -> Result<u128> {
    use std::io::{Seek, SeekFrom};
    let mut f = File::open(path).map_err(io("open", path))?;
    f.seek(SeekFrom::Start(b * BLOCK)).map_err(io("seek", path))?;
    let mut r = f.take(BLOCK);
    let mut buf = vec![0u8; READ.min(len.max(1) as usize)];
    let mut h = Xxh3Default::new();
    loop {
        match r.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => h.update(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(io("read", path)(e)),
        }
    }
    Ok(h.digest128())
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
        assert_eq!(hash_file_serial(&p).unwrap(), expected);
        assert_eq!(hash_bytes(&data), expected);
        let empty = dir.path().join("empty");
        std::fs::write(&empty, b"").unwrap();
        assert_eq!(hash_file(&empty).unwrap(), finish(0, &[xxh3_128(b"")]));
    }
}
