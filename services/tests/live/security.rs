//! Files a running service creates are owner-only: its iceoryx2 shared memory and management
//! files (iceoryx2 without its `dev_permissions` feature) and its calibration store.

use crate::common;

use common::{unique_prefix, ServiceProcess};
use std::collections::HashSet;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// Every file under `dir`, recursively.
fn files(dir: &Path) -> HashSet<PathBuf> {
    let mut found = HashSet::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            found.extend(files(&path));
        } else {
            found.insert(path);
        }
    }
    found
}

fn mode(path: &Path) -> Option<u32> {
    Some(std::fs::metadata(path).ok()?.permissions().mode() & 0o777)
}

#[test]
fn shared_memory_and_store_files_are_owner_only() {
    let roots = [Path::new("/dev/shm"), Path::new("/tmp/iceoryx2")];
    let before: HashSet<PathBuf> = roots.iter().flat_map(|r| files(r)).collect();
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("state/calibrations.sqlite");
    let prefix = unique_prefix("security");
    let service = ServiceProcess::start(&prefix, &["--store", store.to_str().unwrap()], None);
    let created: Vec<PathBuf> = roots
        .iter()
        .flat_map(|r| files(r))
        .filter(|p| !before.contains(p))
        .collect();
    assert!(
        created.iter().any(|p| p.starts_with("/dev/shm")),
        "the service created shared memory: {created:?}"
    );
    for path in &created {
        // iceoryx2's 16-byte global node-id counter is created world-writable by iceoryx2
        // itself (once per machine, by whichever process is first); it holds no data.
        if path.to_string_lossy().ends_with(".global_mgmt") {
            continue;
        }
        let Some(mode) = mode(path) else { continue }; // removed meanwhile
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", path.display());
    }
    for path in [store.clone(), store.with_extension("sqlite-wal")] {
        assert_eq!(mode(&path), Some(0o600), "{}", path.display());
    }
    assert_eq!(mode(store.parent().unwrap()), Some(0o700));
    assert!(service.stop().success());
}
