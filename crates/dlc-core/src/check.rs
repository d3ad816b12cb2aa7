//! The one config check: every config section implements [`Check`], returning every problem it finds as a
//! [`ConfigIssue`] with a key relative to the section (`epochs`, `dsa.batch_size`); the experiment file's
//! check prefixes each with the section's path so the user reads the full key (`train.dsa.epochs`).

/// One problem in a config: which key, and what is wrong with its value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigIssue {
    /// Dotted key, relative to the checked section until [`ConfigIssue::under`] prefixes it.
    pub key: String,
    /// What is wrong, and what is expected.
    pub message: String,
}

impl ConfigIssue {
    /// An issue of `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigIssue { key: key.into(), message: message.into() }
    }

    /// The same issue with `section.` put before its key.
    pub fn under(mut self, section: &str) -> Self {
        if !section.is_empty() {
            self.key =
                if self.key.is_empty() { section.to_string() } else { format!("{section}.{}", self.key) };
        }
        self
    }
}

impl std::fmt::Display for ConfigIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

/// Every issue of a config, as one error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", display_issues(.0))]
pub struct ConfigIssues(pub Vec<ConfigIssue>);

fn display_issues(issues: &[ConfigIssue]) -> String {
    let lines: Vec<String> = issues.iter().map(ToString::to_string).collect();
    lines.join("\n")
}

/// A config section that can say what is wrong with its values.
pub trait Check {
    /// Every problem of this section (empty when it is valid), keys relative to the section.
    fn check(&self) -> Vec<ConfigIssue>;

    /// `Ok` when [`Check::check`] finds nothing, else every issue with `section.` before its key.
    fn validate_as(&self, section: &str) -> Result<(), ConfigIssues> {
        let issues: Vec<ConfigIssue> = self.check().into_iter().map(|i| i.under(section)).collect();
        if issues.is_empty() { Ok(()) } else { Err(ConfigIssues(issues)) }
    }
}

/// The issues of a crate's own `validate()` result: its config error, split into key and message by `split`,
/// or (for any other error) one issue of the whole section.
pub fn issues_of<E: std::fmt::Display>(
    result: Result<(), E>,
    split: impl FnOnce(&E) -> Option<(String, String)>,
) -> Vec<ConfigIssue> {
    match result {
        Ok(()) => Vec::new(),
        Err(e) => match split(&e) {
            Some((key, message)) => vec![ConfigIssue::new(key, message)],
            None => vec![ConfigIssue::new("", e.to_string())],
        },
    }
}

/// Collects issues while checking a section: `require(ok, key, message)` and range helpers.
#[derive(Debug, Default)]
pub struct Issues(pub Vec<ConfigIssue>);

impl Issues {
    /// Records an issue of `key` unless `ok`.
    pub fn require(&mut self, ok: bool, key: &str, message: impl Into<String>) {
        if !ok {
            self.0.push(ConfigIssue::new(key, message));
        }
    }

    /// Records an issue of `key`.
    pub fn push(&mut self, key: &str, message: impl Into<String>) {
        self.0.push(ConfigIssue::new(key, message));
    }

    /// `key` must be a finite number in `[lo, hi]`.
    pub fn in_range(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        self.require(
            v.is_finite() && v >= lo && v <= hi,
            key,
            format!("expected a number in [{lo}, {hi}], found {v}"),
        );
    }

    /// `key` must be a finite number > 0.
    pub fn positive(&mut self, key: &str, v: f64) {
        self.require(v.is_finite() && v > 0.0, key, format!("expected a finite number > 0, found {v}"));
    }

    /// `key` must be at least 1.
    pub fn at_least_one(&mut self, key: &str, v: usize) {
        self.require(v >= 1, key, format!("must be ≥ 1, found {v}"));
    }

    /// The issues of a nested section, with `section.` before their keys.
    pub fn nested(&mut self, section: &str, issues: Vec<ConfigIssue>) {
        self.0.extend(issues.into_iter().map(|i| i.under(section)));
    }

    /// The collected issues.
    pub fn into_vec(self) -> Vec<ConfigIssue> {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Inner(f64);
    impl Check for Inner {
        fn check(&self) -> Vec<ConfigIssue> {
            let mut i = Issues::default();
            i.positive("rate", self.0);
            i.into_vec()
        }
    }
    struct Outer(usize, Inner);
    impl Check for Outer {
        fn check(&self) -> Vec<ConfigIssue> {
            let mut i = Issues::default();
            i.at_least_one("epochs", self.0);
            i.nested("dsa", self.1.check());
            i.into_vec()
        }
    }

    #[test]
    fn keys_are_prefixed_with_every_enclosing_section() {
        let err = Outer(0, Inner(-1.0)).validate_as("train").unwrap_err();
        let keys: Vec<&str> = err.0.iter().map(|i| i.key.as_str()).collect();
        assert_eq!(keys, ["train.epochs", "train.dsa.rate"]);
        assert!(err.to_string().contains("train.dsa.rate: expected a finite number > 0, found -1"), "{err}");
        assert!(Outer(1, Inner(0.5)).validate_as("train").is_ok());
    }
}
