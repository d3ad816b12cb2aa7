//! Content hashes of input files: xxh3-128 over 64 MiB blocks hashed in parallel, combined in block order, so
//! the digest does not depend on the number of threads.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use rayon::prelude::*;
use xxhash_rust::xxh3::{xxh3_128, xxh3_128_with_seed};

use crate::error::{Result, io};

const BLOCK: u64 = 64 << 20;

/// Hash of a byte slice in the same block scheme as [`hash_file`].
pub fn hash_bytes(bytes: &[u8]) -> String {
    let digests: Vec<u128> = bytes.par_chunks(BLOCK as usize).map(xxh3_128).collect();
    finish(bytes.len() as u64, &digests)
}

/// Hash of a file's content, as `xxh3-128:<hex>`.
pub fn hash_file(path: &Path) -> Result<String> {
    let len = std::fs::metadata(path).map_err(io("stat", path))?.len();
    let blocks = len.div_ceil(BLOCK).max(1);
    let digests = (0..blocks)
        .into_par_iter()
        .map(|b| {
            use std::io::{Seek, SeekFrom};
            let mut f = File::open(path).map_err(io("open", path))?;
            f.seek(SeekFrom::Start(b * BLOCK)).map_err(io("seek", path))?;
            let mut buf = Vec::with_capacity(BLOCK.min(len) as usize);
            f.take(BLOCK).read_to_end(&mut buf).map_err(io("read", path))?;
            Ok(xxh3_128(&buf))
        })
        .collect::<Result<Vec<u128>>>()?;
    Ok(finish(len, &digests))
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
}
