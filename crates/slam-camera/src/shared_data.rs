//! Locating the real recordings used by tests and benchmarks.
//!
//! The data folder is `$SLAM_DATA` when set, else `../shared/data` beside the workspace root.
//! Tests use [`require_data!`](crate::require_data): it skips (returns early, printing why)
//! when the data is absent, but fails under `CI=true`, where the data must be present.

use std::path::PathBuf;

/// The folder that holds the shared recordings (it may not exist).
pub fn shared_data_dir() -> PathBuf {
    match std::env::var_os("SLAM_DATA") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")),
    }
}

/// `shared_data_dir().join(relative)` when it exists, else the reason it is unavailable.
pub fn locate(relative: &str) -> Result<PathBuf, String> {
    let root = shared_data_dir();
    let path = root.join(relative);
    if path.exists() {
        Ok(path)
    } else {
        Err(format!("{} not found (set SLAM_DATA to the shared data folder)", path.display()))
    }
}

/// Whether missing data must fail the test run (`CI=true`).
pub fn data_required() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// In a test: evaluates to the path of shared data `$relative`, or returns from the test with
/// a printed reason when it is absent (panics instead under `CI=true`).
#[macro_export]
macro_rules! require_data {
    ($relative:expr) => {
        match $crate::shared_data::locate($relative) {
            Ok(path) => path,
            Err(reason) => {
                if $crate::shared_data::data_required() {
                    panic!("CI=true and shared data is missing: {reason}");
                }
                eprintln!("skipped: {reason}");
                return;
            }
        }
    };
}
