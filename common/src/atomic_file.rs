//! Files written whole or not at all: the bytes go into a temporary file beside the target,
//! synced, then renamed over it, so a reader never sees half a file and a process killed
//! mid-write leaves the old file (or none) plus a temporary one that
//! [`is_temporary`] recognises and a rerun may delete.
//!
//! Caches, manifests, datasets, checkpoints and plots all write this way.

use std::io::Write;
use std::path::Path;

/// What every temporary file's name ends with; they are named `.{target name}.{random}.tmp`.
pub const TEMP_SUFFIX: &str = ".tmp";

/// Permissions of a written file: readable by everyone, as a file created without the
/// temporary file's private 0600 would be under the usual umask.
#[cfg(unix)]
const MODE: u32 = 0o644;

/// Writes `bytes` to `path` atomically, creating the parent directory if needed. The error is
/// the I/O error; callers add which file it was.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut tmp =
        tempfile::Builder::new().prefix(&format!(".{name}.")).suffix(TEMP_SUFFIX).tempfile_in(dir)?;
    tmp.write_all(bytes)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file().set_permissions(std::fs::Permissions::from_mode(MODE))?;
    }
    // On disk before the rename, so a crash cannot leave `path` naming an empty file.
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Whether `path` is named like a temporary file [`write_atomically`] makes.
#[must_use]
pub fn is_temporary(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.') && n.ends_with(TEMP_SUFFIX))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_files_readable_by_all_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("a.json");
        write_atomically(&path, b"first").unwrap();
        write_atomically(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let names: Vec<_> =
            std::fs::read_dir(path.parent().unwrap()).unwrap().map(|e| e.unwrap().path()).collect();
        assert_eq!(names, std::slice::from_ref(&path));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, MODE);
        }
    }

    #[test]
    fn recognises_its_temporaries() {
        assert!(is_temporary(Path::new("/d/.box-000.safetensors.Ab12Cd.tmp")));
        assert!(!is_temporary(Path::new("/d/box-000.safetensors")));
        assert!(!is_temporary(Path::new("/d/notes.tmp")));
    }

    #[test]
    fn a_directory_in_the_way_is_an_error_and_nothing_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("taken");
        std::fs::create_dir(&path).unwrap();
        assert!(write_atomically(&path, b"x").is_err());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().path()).collect();
        assert_eq!(left, [path]);
    }
}
