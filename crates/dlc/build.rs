//! Build script of the `dlc` binary: records the git commit the binary is built from, as the environment
//! variable `DLC_GIT_COMMIT` (`<sha>`, `<sha>-dirty` when tracked files differ from the commit, or
//! `unknown` outside a git checkout or without git), for `dlc --version` and the report's `manifest.json`.
//!
//! It reruns only when the commit or the sources can have changed: the worktree's `HEAD`, the branch's ref
//! (loose or packed), the index, and the workspace's `crates/`, `Cargo.toml` and `Cargo.lock` (so an edit
//! turns the flag to `-dirty` at the next build). Edits elsewhere (README, tests, data) do not rerun it.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(root)
        .args(args)
        // `git status` must not refresh (write) the index: that would change a file watched below and make
        // every build rerun this script.
        .env("GIT_OPTIONAL_LOCKS", "0")
        .output()
        .ok()
        .filter(|o| o.status.success())?;
    Some(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Prints `rerun-if-changed` for `path` if it exists (a missing path would make cargo rerun every time).
fn watch(path: &Path) {
    if path.exists() {
        println!("cargo:rerun-if-changed={}", path.display());
    }
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let manifest_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let root = manifest_dir.join("../..");
    let commit = match git(&root, &["rev-parse", "HEAD"]) {
        Some(sha) if !sha.is_empty() => {
            let dirty =
                git(&root, &["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            // The per-worktree git dir holds HEAD and the index; the common dir holds refs and packed-refs.
            let abs = |p: Option<String>| p.map(|p| root.join(p));
            if let Some(git_dir) = abs(git(&root, &["rev-parse", "--git-dir"])) {
                watch(&git_dir.join("HEAD"));
                watch(&git_dir.join("index"));
            }
            if let Some(common) = abs(git(&root, &["rev-parse", "--git-common-dir"])) {
                watch(&common.join("packed-refs"));
                if let Some(branch) = git(&root, &["symbolic-ref", "-q", "HEAD"]) {
                    watch(&common.join(branch));
                }
            }
            for p in ["crates", "Cargo.toml", "Cargo.lock"] {
                watch(&root.join(p));
            }
            if dirty { format!("{sha}-dirty") } else { sha }
        }
        _ => "unknown".to_string(),
    };
    println!("cargo:rustc-env=DLC_GIT_COMMIT={commit}");
}
