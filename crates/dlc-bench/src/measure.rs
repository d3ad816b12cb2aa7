//! Running a command as a child process and measuring its wall time and peak resident memory (wait4).

use std::process::{Command, Stdio};
use std::time::Instant;

use crate::{BenchError, Result, io};

/// What one measured run produced.
#[derive(Debug, Clone)]
pub struct Measured {
    /// Wall time in seconds, spawn to exit.
    pub wall_s: f64,
    /// Peak resident set size of the child in bytes.
    pub peak_rss: u64,
    /// The child's standard output.
    pub stdout: String,
}

/// Runs `cmd` to completion, failing with its stderr if it exits non-zero.
pub fn run(what: &str, mut cmd: Command) -> Result<Measured> {
    cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
    let start = Instant::now();
    let child = cmd.spawn().map_err(io(format!("start {what}")))?;
    let pid = child.id() as libc::pid_t;
    // Read the pipes on threads so a chatty child cannot block on a full pipe before it exits.
    let mut child = child;
    let out = child.stdout.take();
    let err = child.stderr.take();
    let read = |p: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut p) = p {
                let _ = p.read_to_string(&mut s);
            }
            s
        })
    };
    let out_t = read(out.map(|p| Box::new(p) as Box<dyn std::io::Read + Send>));
    let err_t = read(err.map(|p| Box::new(p) as Box<dyn std::io::Read + Send>));
    let (status, rss_kb) = wait4(pid).map_err(io(format!("wait for {what}")))?;
    let wall_s = start.elapsed().as_secs_f64();
    let stdout = out_t.join().unwrap_or_default();
    let stderr = err_t.join().unwrap_or_default();
    if status != 0 {
        return Err(BenchError::Command {
            what: what.to_string(),
            detail: format!("exit status {status}: {}", stderr.trim()),
        });
    }
    Ok(Measured { wall_s, peak_rss: rss_kb * 1024, stdout })
}

/// Waits for `pid`, returning its exit status and its peak RSS in KiB (Linux `ru_maxrss`).
#[allow(unsafe_code)]
fn wait4(pid: libc::pid_t) -> std::io::Result<(i32, u64)> {
    let mut status: libc::c_int = 0;
    // SAFETY: `rusage` is a plain C struct for which all-zero bytes are a valid value.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointers to locals; `pid` is our own child, not yet reaped.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let code = if libc::WIFEXITED(status) { libc::WEXITSTATUS(status) } else { 128 + libc::WTERMSIG(status) };
    Ok((code, usage.ru_maxrss.max(0) as u64))
}
