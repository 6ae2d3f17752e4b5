//! Where tests find the real third-party data (motion capture, H-Anim
//! avatars, the HRTF set): one helper for every crate's tests.
//!
//! The directory is `$LIVINGSPACE_TEST_DATA` (relative paths are taken from
//! the workspace root), else `../shared/data` beside the workspace. A test
//! asks for a file with [`require`]: when it is missing the test is told to
//! skip (with a line saying which file), unless `LIVINGSPACE_REQUIRE_DATA=1`
//! (CI sets it), where absence is a failure.
//!
//! It reads the environment and the data directory, so it is built only for
//! the crate's own tests and with feature `testdata`, which other crates
//! turn on in their `[dev-dependencies]`: not part of the API. Uses nothing
//! else in the crate.

use std::path::{Path, PathBuf};

/// The workspace root (this crate lives one level below it).
#[must_use]
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The test data directory, whether or not it exists.
#[must_use]
pub fn data_dir() -> PathBuf {
    match std::env::var_os("LIVINGSPACE_TEST_DATA") {
        Some(dir) => workspace_root().join(dir),
        None => workspace_root().join("../shared/data"),
    }
}

fn required() -> bool {
    std::env::var("LIVINGSPACE_REQUIRE_DATA").is_ok_and(|v| v == "1")
}

/// The path of `rel` inside the data directory, or `None` (after saying so
/// on stderr) when it is absent and data is not required.
///
/// # Panics
///
/// When the file is absent and `LIVINGSPACE_REQUIRE_DATA=1`.
#[must_use]
pub fn require(rel: &str) -> Option<PathBuf> {
    let path = data_dir().join(rel);
    if path.exists() {
        return Some(path);
    }
    let msg = format!(
        "test data {} is missing (set LIVINGSPACE_TEST_DATA to the directory holding {rel})",
        path.display()
    );
    assert!(
        !required(),
        "{msg}; LIVINGSPACE_REQUIRE_DATA=1 makes this a failure"
    );
    eprintln!("skipping: {msg}");
    None
}

/// Every file in the data subdirectory `dir` whose name ends in one of
/// `exts`, sorted; `None` as for [`require`].
#[must_use]
pub fn files(dir: &str, exts: &[&str]) -> Option<Vec<PathBuf>> {
    let path = require(dir)?;
    let mut out: Vec<PathBuf> = std::fs::read_dir(&path)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| exts.iter().any(|e| n.ends_with(e)))
        })
        .collect();
    out.sort();
    assert!(
        !(out.is_empty() && required()),
        "no {exts:?} files in {}",
        path.display()
    );
    Some(out)
}

/// The walking clips that dead reckoning's goal (issue 4) is measured on,
/// as the endings of their names in `bvh/`.
pub const WALKING_CLIPS: [&str; 4] = [
    "walk.bvh",
    "walk_stop.bvh",
    "turn.bvh",
    "turn-left_normal_001.bvh",
];

/// The files of [`WALKING_CLIPS`], sorted; `None` as for [`require`].
#[must_use]
pub fn walking_clips() -> Option<Vec<PathBuf>> {
    files("bvh", &WALKING_CLIPS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_shared_data_or_says_why_not() {
        if let Some(bvh) = files("bvh", &[".bvh"]) {
            assert!(bvh.iter().any(|p| p.ends_with("cmu_02_01_walk.bvh")));
        }
        assert!(workspace_root().join("Cargo.toml").exists());
    }
}
