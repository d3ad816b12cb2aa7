//! Facts about this binary's build.

/// The git commit the binary was built from (`unknown` when built outside a git checkout).
pub const COMMIT: &str = match option_env!("DLC_GIT_COMMIT") {
    Some(c) => c,
    None => "unknown",
};
