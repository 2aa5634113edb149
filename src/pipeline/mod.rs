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

/// Reads an input file whole, refusing what is not a regular file (a FIFO would block
/// forever, `/dev/zero` never ends) and a file larger than `max_bytes`, in words that
/// name neither the path nor the role (the caller adds both).
pub fn read_input_file(path: &std::path::Path, max_bytes: u64) -> Result<Vec<u8>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    if meta.len() > max_bytes {
        return Err(format!(
            "{} bytes, more than the {} MiB lp reads from one file",
            meta.len(),
            max_bytes >> 20
        ));
    }
    std::fs::read(path).map_err(|e| e.to_string())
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
            read_input_file(&file, 7).unwrap_err(),
            "8 bytes, more than the 0 MiB lp reads from one file"
        );
        // A folder, a character device that never ends, and a FIFO nobody writes to
        // (reading it would block forever): refused before any read.
        let fifo = dir.join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.is_ok_and(|s| s.success()), "mkfifo failed");
        for p in [dir.as_path(), std::path::Path::new("/dev/zero"), &fifo] {
            assert_eq!(
                read_input_file(p, MAX_INPUT_FILE_BYTES).unwrap_err(),
                "not a regular file",
                "{}",
                p.display()
            );
        }
        assert!(read_input_file(&dir.join("none"), 8)
            .unwrap_err()
            .contains("No such file"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
