//! This process's peak resident memory as Linux reports it: `VmHWM` in `/proc/self/status`, reset to the
//! current resident size by writing `5` to `/proc/self/clear_refs`, so that each stage of a run can be given
//! its own peak. Off Linux, or where the kernel refuses, both calls say so (`None`, `false`).

use std::path::Path;

const STATUS: &str = "/proc/self/status";
const CLEAR_REFS: &str = "/proc/self/clear_refs";

/// The peak resident memory of this process in bytes (`VmHWM`), since it started or since the last
/// [`reset_peak_rss`]; `None` where `/proc/self/status` does not give it.
pub fn peak_rss_bytes() -> Option<u64> {
    std::fs::read_to_string(Path::new(STATUS)).ok().as_deref().and_then(parse_vm_hwm)
}

/// Resets the peak ([`peak_rss_bytes`]) to the current resident memory; false when the kernel does not
/// allow it (then the peak keeps counting from the start of the process).
pub fn reset_peak_rss() -> bool {
    std::fs::write(Path::new(CLEAR_REFS), b"5").is_ok()
}

/// The `VmHWM:` line of a `/proc/<pid>/status` text, in bytes (the kernel writes it in kB).
pub fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?;
    let kb = line.trim().strip_suffix("kB")?.trim().parse::<u64>().ok()?;
    kb.checked_mul(1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MB: u64 = 1 << 20;

    #[test]
    fn the_vm_hwm_line_is_read_in_bytes_and_anything_else_is_none() {
        let status = "Name:\tdlc\nVmPeak:\t  900 kB\nVmHWM:\t  218368 kB\nVmRSS:\t   13564 kB\n";
        assert_eq!(parse_vm_hwm(status), Some(218_368 * 1024));
        assert_eq!(parse_vm_hwm("VmRSS:\t 1 kB\n"), None);
        assert_eq!(parse_vm_hwm("VmHWM:\t lots kB\n"), None);
        assert_eq!(parse_vm_hwm("VmHWM:\t 12 MB\n"), None);
    }

    /// A touched 200 MB allocation raises the peak by about its size; once it is freed, a reset brings the
    /// peak back down (other tests of this binary allocate far less than the margins).
    #[cfg(target_os = "linux")]
    #[test]
    fn the_peak_follows_a_known_allocation_and_falls_after_a_reset() {
        assert!(peak_rss_bytes().is_some(), "no VmHWM in {STATUS}");
        assert!(reset_peak_rss(), "writing 5 to {CLEAR_REFS} was refused");
        let base = peak_rss_bytes().unwrap_or(u64::MAX);
        let size = 200 * MB as usize;
        let mut block = vec![0u8; size];
        for page in block.chunks_mut(4096) {
            page[0] = 1;
        }
        let touched = std::hint::black_box(&block).iter().step_by(4096).filter(|&&b| b == 1).count();
        assert_eq!(touched, size / 4096);
        let peak = peak_rss_bytes().unwrap_or(0);
        assert!(peak >= base + 190 * MB, "peak {} MB after touching 200 MB over {} MB", peak / MB, base / MB);
        drop(block);
        // Without a reset the peak stays (within the kernel's lag in counting the pages just unmapped).
        let kept = peak_rss_bytes().unwrap_or(0);
        assert!(kept + 16 * MB >= peak, "peak {} MB after freeing, {} MB before", kept / MB, peak / MB);
        assert!(reset_peak_rss());
        let after = peak_rss_bytes().unwrap_or(u64::MAX);
        assert!(
            after + 150 * MB <= peak,
            "peak {} MB after freeing and a reset, {} MB before",
            after / MB,
            peak / MB
        );
    }
}
