//! The pipeline engine: YAML spec -> resolved DAG -> cached, parallel execution.
//!
//! This layer knows how stages connect, how artifacts are keyed, stored, locked
//! and verified, but not what any stage computes: stage implementations arrive
//! through the [`stage::Registry`] trait.

pub mod dag;
pub mod executor;
pub mod key;
pub mod run;
pub mod shard;
pub mod slurm;
pub mod spec;
pub mod stage;
pub mod store;

/// The most bytes lp reads from a data file a stage declares, or from an `lp predict`
/// environment file: they are read whole into memory.
pub const MAX_INPUT_FILE_BYTES: u64 = 2 << 30;

/// Why [`read_input_file`] refused a file; its words name neither the path nor the role
/// (the caller adds both, or words its own, as the config reader does).
#[derive(Debug)]
pub enum InputFileError {
    Io(std::io::Error),
    /// A FIFO (which would block forever), a device (`/dev/zero` never ends), a folder.
    NotAFile,
    TooLarge {
        bytes: u64,
        max: u64,
    },
}

impl std::fmt::Display for InputFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InputFileError::Io(e) => write!(f, "{e}"),
            InputFileError::NotAFile => write!(f, "not a regular file"),
            InputFileError::TooLarge { bytes, max } => write!(
                f,
                "{bytes} bytes, more than the {} MiB lp reads from one file",
                max >> 20
            ),
        }
    }
}

/// `text` without a leading UTF-8 byte-order mark, which some editors write: it is not
/// part of the text (JSON's parser refuses it, and YAML's reads it as a document of its
/// own, so a file of two lines or more fails as "more than one document").
pub fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Reads an input file whole, refusing what is not a regular file and a file larger
/// than `max_bytes` before reading it.
pub fn read_input_file(path: &std::path::Path, max_bytes: u64) -> Result<Vec<u8>, InputFileError> {
    let meta = std::fs::metadata(path).map_err(InputFileError::Io)?;
    if !meta.is_file() {
        return Err(InputFileError::NotAFile);
    }
    if meta.len() > max_bytes {
        return Err(InputFileError::TooLarge {
            bytes: meta.len(),
            max: max_bytes,
        });
    }
    std::fs::read(path).map_err(InputFileError::Io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_files_must_be_regular_and_bounded() {
        let dir = std::env::temp_dir().join(format!("lp-input-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a.csv");
        std::fs::write(&file, b"x,y\n1,2\n").unwrap();
        assert_eq!(read_input_file(&file, 8).unwrap(), b"x,y\n1,2\n");
        assert_eq!(
            read_input_file(&file, 7).unwrap_err().to_string(),
            "8 bytes, more than the 0 MiB lp reads from one file"
        );
        // A folder, a character device that never ends, and a FIFO nobody writes to
        // (reading it would block forever): refused before any read.
        let fifo = dir.join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.is_ok_and(|s| s.success()), "mkfifo failed");
        for p in [dir.as_path(), std::path::Path::new("/dev/zero"), &fifo] {
            assert_eq!(
                read_input_file(p, MAX_INPUT_FILE_BYTES)
                    .unwrap_err()
                    .to_string(),
                "not a regular file",
                "{}",
                p.display()
            );
        }
        assert!(read_input_file(&dir.join("none"), 8)
            .unwrap_err()
            .to_string()
            .contains("No such file"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
