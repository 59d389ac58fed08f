//! Crash-safe output: write to a temporary file beside the target, then rename over it, so an
//! interrupted run never leaves a half-written file where a previous good one stood.

use super::FormatError;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A file being written; it appears under its final name only on [`AtomicFile::commit`].
/// Dropped without commit, the temporary file is removed.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    writer: Option<BufWriter<std::fs::File>>,
}

impl AtomicFile {
    /// A temporary file beside `target`, renamed onto it by `commit`.
    pub fn create(target: &Path) -> Result<Self, FormatError> {
        let wrap = |source| FormatError::Write {
            path: target.to_path_buf(),
            source,
        };
        if let Some(parent) = target.parent() {
            if !parent.as_os_str().is_empty() {
                std::fs::create_dir_all(parent).map_err(wrap)?;
            }
        }
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = target.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        let file = std::fs::File::create(&tmp).map_err(wrap)?;
        Ok(AtomicFile {
            target: target.to_path_buf(),
            tmp,
            writer: Some(BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// The temporary path (for writers that need a path, such as a video encoder).
    pub fn tmp_path(&self) -> &Path {
        &self.tmp
    }

    /// The file this one becomes.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes, syncs and renames into place.
    pub fn commit(mut self) -> Result<(), FormatError> {
        let wrap = |source| FormatError::Write {
            path: self.target.clone(),
            source,
        };
        if let Some(w) = self.writer.take() {
            let file = w.into_inner().map_err(|e| wrap(e.into_error()))?;
            file.sync_all().map_err(wrap)?;
        }
        std::fs::rename(&self.tmp, &self.target).map_err(wrap)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer.as_mut().expect("write after commit").write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.writer.as_mut().expect("flush after commit").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.is_some() || self.tmp.exists() {
            self.writer = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes bytes to `target` atomically.
pub fn write_bytes(target: &Path, bytes: &[u8]) -> Result<(), FormatError> {
    let mut f = AtomicFile::create(target)?;
    f.write_all(bytes).map_err(|source| FormatError::Write {
        path: target.to_path_buf(),
        source,
    })?;
    f.commit()
}

/// Renames a finished temporary file over `target` (for encoders that write to a path).
pub fn commit_path(tmp: &Path, target: &Path) -> Result<(), FormatError> {
    std::fs::rename(tmp, target).map_err(|source| FormatError::Write {
        path: target.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_file_leaves_the_old_one_intact() -> Result<(), FormatError> {
        let dir = tempfile::tempdir().expect("tempdir");
        let target = dir.path().join("a.txt");
        write_bytes(&target, b"old")?;
        {
            let mut f = AtomicFile::create(&target)?;
            f.write_all(b"new, half written").expect("write");
            // dropped without commit: an interrupted run
        }
        assert_eq!(std::fs::read(&target).expect("read"), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 1);
        write_bytes(&target, b"new")?;
        assert_eq!(std::fs::read(&target).expect("read"), b"new");
        Ok(())
    }
}
