//! The one way l2m writes a file: to a temporary file in the same folder,
//! flushed to disk, then renamed over the destination (and the folder
//! synced), so that a reader never sees a partial file and an interrupted
//! write leaves the old file, if any, as it was. Built on `tempfile`.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// An error of [`write_atomic`] or [`AtomicFile`], naming the destination.
#[derive(Debug, thiserror::Error)]
#[error("{}: {action}: {source}", path.display())]
pub struct WriteError {
    /// The file being written.
    pub path: PathBuf,
    /// What failed (`creating a temporary file`, `writing`, `renaming into place`).
    pub action: &'static str,
    /// The operating system's error.
    #[source]
    pub source: io::Error,
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Checks, before any work is done, that `path` can be written as a file:
/// nothing is there, or a regular file (which the write will replace). A
/// folder or anything else at that path is an error naming it, so that a
/// long run does not find out only when it writes its results.
pub fn check_output_file(path: impl AsRef<Path>) -> Result<(), WriteError> {
    let path = path.as_ref();
    let fail = |source| WriteError {
        path: path.to_path_buf(),
        action: "checking the output path",
        source,
    };
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) => Err(fail(io::Error::other(if m.is_dir() {
            "a folder is there, where the run will write a file"
        } else {
            "something other than a file is there"
        }))),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(fail(e)),
    }
}

/// A file that appears at its destination only on [`AtomicFile::commit`];
/// dropped before that, it leaves nothing behind (the temporary file is
/// removed) and the destination untouched.
#[derive(Debug)]
pub struct AtomicFile {
    tmp: tempfile::NamedTempFile,
    path: PathBuf,
}

/// Removes, from `folder`, the temporary files that a killed writer left
/// there: `{prefix}` + six random letters or digits + `.tmp`, the names
/// `tempfile` gives (the atomic writers here and in `l2m-nn` use a prefix
/// per destination, `.{file name}.`). A run that writes the same file again
/// thus leaves nothing of the killed one behind. Best effort: a file that
/// cannot be listed or removed stays.
pub fn remove_stale_temporaries(folder: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(prefix)) else {
            continue;
        };
        let stale = rest
            .strip_suffix(".tmp")
            .is_some_and(|r| r.len() == 6 && r.bytes().all(|b| b.is_ascii_alphanumeric()));
        if stale && e.file_type().is_ok_and(|t| t.is_file()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

impl AtomicFile {
    /// Starts writing `path` (its folder must exist), after removing the
    /// temporary files a killed writer of `path` left beside it
    /// ([`remove_stale_temporaries`]).
    pub fn create(path: impl AsRef<Path>) -> Result<Self, WriteError> {
        let path = path.as_ref().to_path_buf();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        remove_stale_temporaries(folder_of(&path), &prefix);
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        // The file that lands at the destination is an ordinary output
        // file: the mode `File::create` gives (0o666 less the umask), not a
        // temporary file's private 0o600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o666));
        }
        let tmp = builder
            .tempfile_in(folder_of(&path))
            .map_err(|source| WriteError {
                path: path.clone(),
                action: "creating a temporary file beside it",
                source,
            })?;
        Ok(Self { tmp, path })
    }

    /// The destination.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary file being written.
    pub fn file(&mut self) -> &mut File {
        self.tmp.as_file_mut()
    }

    /// Flushes the data to disk and renames the file into place.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let path = self.path;
        let err = |action, source| WriteError {
            path: path.clone(),
            action,
            source,
        };
        self.tmp.flush().map_err(|e| err("writing", e))?;
        self.tmp
            .as_file()
            .sync_all()
            .map_err(|e| err("flushing to disk", e))?;
        self.tmp
            .persist(&path)
            .map_err(|e| err("renaming into place", e.error))?;
        // Make the rename itself durable; a folder that cannot be opened
        // for syncing (some file systems) does not undo the write.
        if let Ok(dir) = File::open(folder_of(&path)) {
            let _ = dir.sync_all();
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.tmp.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.tmp.flush()
    }
}

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), WriteError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|source| WriteError {
        path: f.path().to_path_buf(),
        action: "writing",
        source,
    })?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("l2m-core-fsio-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn output_paths_that_cannot_be_files_are_named_before_any_work() {
        let d = scratch("check");
        assert!(check_output_file(d.join("absent.json")).is_ok());
        std::fs::write(d.join("file.json"), b"x").unwrap();
        assert!(check_output_file(d.join("file.json")).is_ok());
        std::fs::create_dir_all(d.join("dir.md")).unwrap();
        let e = check_output_file(d.join("dir.md")).unwrap_err().to_string();
        assert!(
            e.contains("dir.md") && e.contains("a folder is there"),
            "{e}"
        );
    }

    #[test]
    fn a_killed_writers_temporary_is_removed_by_the_next_write() {
        let d = scratch("stale");
        let p = d.join("m.json");
        // What a killed writer of m.json leaves, and files that only look alike.
        let stale = d.join(".m.json.Ab3dE9.tmp");
        let others = [
            ".m.json.x.Ab3dE9.tmp",
            ".m.json.toolong1.tmp",
            ".n.json.Ab3dE9.tmp",
        ];
        std::fs::write(&stale, b"torn").unwrap();
        for o in others {
            std::fs::write(d.join(o), b"x").unwrap();
        }
        write_atomic(&p, b"whole").unwrap();
        assert!(!stale.exists());
        for o in others {
            assert!(d.join(o).exists(), "{o} is not m.json's");
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"whole");
    }

    #[test]
    fn writes_replace_whole_files_and_leave_no_temporary_behind() {
        let d = scratch("replace");
        let p = d.join("a.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["a.json"]);
    }

    /// Outputs get an ordinary file's mode (0o666 less the umask), not a
    /// temporary file's 0o600.
    #[cfg(unix)]
    #[test]
    fn written_files_have_an_ordinary_mode() {
        use std::os::unix::fs::PermissionsExt;
        let d = scratch("mode");
        let ours = d.join("ours.txt");
        write_atomic(&ours, b"x").unwrap();
        let plain = d.join("plain.txt");
        std::fs::write(&plain, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&ours), mode(&plain));
    }

    #[test]
    fn an_uncommitted_file_leaves_the_old_one_as_it_was() {
        let d = scratch("drop");
        let p = d.join("keep.txt");
        write_atomic(&p, b"good").unwrap();
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"half of a new").unwrap();
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"good");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    }

    #[test]
    fn errors_name_the_destination() {
        let d = scratch("missing");
        let p = d.join("no/such/folder/x.bin");
        let e = write_atomic(&p, b"x").unwrap_err().to_string();
        assert!(e.contains("no/such/folder/x.bin"), "{e}");
        // A folder as the destination fails at the rename and keeps it.
        let e = write_atomic(&d, b"x").unwrap_err().to_string();
        assert!(e.contains("renaming into place"), "{e}");
        assert!(d.is_dir());
    }
}
