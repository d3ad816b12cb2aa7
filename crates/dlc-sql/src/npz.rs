//! NumPy's `.npz` written by hand: a zip archive of stored (uncompressed) `.npy` v1.0 entries, with CRC-32
//! and ZIP64 records when an entry or the archive passes 4 GiB — what `numpy.load` reads.

use std::io::{self, Seek, SeekFrom, Write};

/// The `.npy` v1.0 header of an array of `descr` (e.g. `<f4`) and `shape` in C order, padded so that the
/// data starts at a multiple of 64 bytes.
pub fn npy_header(descr: &str, shape: &[u64]) -> Vec<u8> {
    let shape = match shape {
        [n] => format!("({n},)"),
        dims => format!("({})", dims.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")),
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}").into_bytes();
    // magic (6) + version (2) + header length (2) + dict + '\n' ≡ 0 (mod 64)
    let pad = (64 - (10 + dict.len() + 1) % 64) % 64;
    dict.extend(std::iter::repeat_n(b' ', pad));
    dict.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((dict.len() as u16).to_le_bytes());
    out.extend(dict);
    out
}

/// The `descr` prefix of multi-byte numbers on this machine (`.npy` data is written in native order).
pub fn byte_order() -> char {
    if cfg!(target_endian = "little") { '<' } else { '>' }
}

const U32_MAX: u64 = 0xFFFF_FFFF;
/// DOS date 1980-01-01 (entries carry no meaningful time).
const DOS_DATE: u16 = (1 << 5) | 1;

struct Entry {
    name: String,
    crc: u32,
    size: u64,
    offset: u64,
}

/// A zip archive of stored entries being written to a seekable output.
pub struct ZipWriter<W: Write + Seek> {
    out: W,
    offset: u64,
    entries: Vec<Entry>,
}

/// Counts and hashes what passes through.
struct Hashing<'a, W: Write> {
    inner: &'a mut W,
    hasher: crc32fast::Hasher,
    written: u64,
}

impl<W: Write> Write for Hashing<'_, W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.written += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Write + Seek> ZipWriter<W> {
    /// Starts an archive at the beginning of `out`.
    pub fn new(out: W) -> Self {
        Self { out, offset: 0, entries: Vec::new() }
    }

    /// Adds a stored entry of exactly `size` bytes, which `fill` writes; its CRC is patched in afterwards.
    pub fn add(
        &mut self,
        name: &str,
        size: u64,
        fill: impl FnOnce(&mut dyn Write) -> io::Result<()>,
    ) -> io::Result<()> {
        let offset = self.offset;
        let zip64 = size >= U32_MAX;
        let mut h = Vec::with_capacity(30 + name.len() + 20);
        h.extend(0x0403_4b50u32.to_le_bytes());
        h.extend((if zip64 { 45u16 } else { 20 }).to_le_bytes());
        h.extend(0u16.to_le_bytes()); // flags
        h.extend(0u16.to_le_bytes()); // stored
        h.extend(0u16.to_le_bytes()); // time
        h.extend(DOS_DATE.to_le_bytes());
        h.extend(0u32.to_le_bytes()); // CRC, patched below
        let small = if zip64 { U32_MAX as u32 } else { size as u32 };
        h.extend(small.to_le_bytes());
        h.extend(small.to_le_bytes());
        h.extend((name.len() as u16).to_le_bytes());
        h.extend((if zip64 { 20u16 } else { 0 }).to_le_bytes());
        h.extend(name.as_bytes());
        if zip64 {
            h.extend(1u16.to_le_bytes());
            h.extend(16u16.to_le_bytes());
            h.extend(size.to_le_bytes());
            h.extend(size.to_le_bytes());
        }
        self.out.write_all(&h)?;
        let mut hw = Hashing { inner: &mut self.out, hasher: crc32fast::Hasher::new(), written: 0 };
        fill(&mut hw)?;
        let (crc, written) = (hw.hasher.finalize(), hw.written);
        if written != size {
            return Err(io::Error::other(format!(
                "zip entry {name}: {written} bytes written, {size} announced"
            )));
        }
        let end = offset + h.len() as u64 + size;
        self.out.seek(SeekFrom::Start(offset + 14))?;
        self.out.write_all(&crc.to_le_bytes())?;
        self.out.seek(SeekFrom::Start(end))?;
        self.offset = end;
        self.entries.push(Entry { name: name.to_string(), crc, size, offset });
        Ok(())
    }

    /// Writes the central directory (and ZIP64 end records when needed); returns the output.
    pub fn finish(mut self) -> io::Result<W> {
        let cd_offset = self.offset;
        let mut cd = Vec::new();
        for e in &self.entries {
            let mut extra = Vec::new();
            if e.size >= U32_MAX {
                extra.extend(e.size.to_le_bytes());
                extra.extend(e.size.to_le_bytes());
            }
            if e.offset >= U32_MAX {
                extra.extend(e.offset.to_le_bytes());
            }
            let zip64 = !extra.is_empty();
            cd.extend(0x0201_4b50u32.to_le_bytes());
            cd.extend((0x0300u16 | 45).to_le_bytes()); // made by: Unix, spec 4.5
            cd.extend((if zip64 { 45u16 } else { 20 }).to_le_bytes());
            cd.extend(0u16.to_le_bytes());
            cd.extend(0u16.to_le_bytes());
            cd.extend(0u16.to_le_bytes());
            cd.extend(DOS_DATE.to_le_bytes());
            cd.extend(e.crc.to_le_bytes());
            let size = if e.size >= U32_MAX { U32_MAX as u32 } else { e.size as u32 };
            cd.extend(size.to_le_bytes());
            cd.extend(size.to_le_bytes());
            cd.extend((e.name.len() as u16).to_le_bytes());
            cd.extend((if zip64 { extra.len() as u16 + 4 } else { 0 }).to_le_bytes());
            cd.extend(0u16.to_le_bytes()); // comment
            cd.extend(0u16.to_le_bytes()); // disk
            cd.extend(0u16.to_le_bytes()); // internal attributes
            cd.extend((0o100_644u32 << 16).to_le_bytes());
            let off = if e.offset >= U32_MAX { U32_MAX as u32 } else { e.offset as u32 };
            cd.extend(off.to_le_bytes());
            cd.extend(e.name.as_bytes());
            if zip64 {
                cd.extend(1u16.to_le_bytes());
                cd.extend((extra.len() as u16).to_le_bytes());
                cd.extend(extra);
            }
        }
        self.out.write_all(&cd)?;
        let cd_size = cd.len() as u64;
        let n = self.entries.len() as u64;
        let zip64 = n >= 0xFFFF || cd_offset >= U32_MAX || cd_size >= U32_MAX;
        let mut end = Vec::new();
        if zip64 {
            let record = cd_offset + cd_size;
            end.extend(0x0606_4b50u32.to_le_bytes());
            end.extend(44u64.to_le_bytes());
            end.extend((0x0300u16 | 45).to_le_bytes());
            end.extend(45u16.to_le_bytes());
            end.extend(0u32.to_le_bytes());
            end.extend(0u32.to_le_bytes());
            end.extend(n.to_le_bytes());
            end.extend(n.to_le_bytes());
            end.extend(cd_size.to_le_bytes());
            end.extend(cd_offset.to_le_bytes());
            end.extend(0x0706_4b50u32.to_le_bytes());
            end.extend(0u32.to_le_bytes());
            end.extend(record.to_le_bytes());
            end.extend(1u32.to_le_bytes());
        }
        end.extend(0x0605_4b50u32.to_le_bytes());
        end.extend(0u16.to_le_bytes());
        end.extend(0u16.to_le_bytes());
        let n16 = n.min(0xFFFF) as u16;
        end.extend(n16.to_le_bytes());
        end.extend(n16.to_le_bytes());
        end.extend((cd_size.min(U32_MAX) as u32).to_le_bytes());
        end.extend((cd_offset.min(U32_MAX) as u32).to_le_bytes());
        end.extend(0u16.to_le_bytes());
        self.out.write_all(&end)?;
        self.out.flush()?;
        Ok(self.out)
    }
}
