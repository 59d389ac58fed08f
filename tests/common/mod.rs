//! Helpers shared by the integration tests.

use std::path::PathBuf;

/// `../shared/fixtures`, or `None` (with a note) where it is absent; in CI (CI set) a missing
/// folder fails the test instead.
pub fn fixtures() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures");
    if p.is_dir() {
        Some(p)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "{} is missing, and CI must run the fixture tests",
            p.display()
        );
    } else {
        eprintln!(
            "skipping: {} not found (fixture tests run where ../shared is present)",
            p.display()
        );
        None
    }
}
