//! Reading a file a user names: only regular files, and at most a size limit, so that
//! `/dev/zero`, a FIFO or a multi-gigabyte file is refused with one line instead of being read
//! until memory runs out. The lowest crate of the workspace that reads user files, so every
//! command (configuration, mechanism, EtherCAT and log files) shares it.

use std::fmt;
use std::io::Read;
use std::path::Path;

/// Size limit of a text input (configuration or mechanism file): far above any real one.
pub const MAX_TEXT_BYTES: u64 = 16 * 1024 * 1024;

/// Why a file was not read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// The operating system refused (missing file, permissions, …).
    #[error("{message}")]
    Io {
        /// The OS error kind (`NotFound` for a missing file).
        kind: std::io::ErrorKind,
        /// The OS error text.
        message: String,
    },
    /// A directory, device, FIFO or socket.
    #[error("not a regular file ({0})")]
    NotRegular(&'static str),
    /// Larger than the limit.
    #[error("too large ({})", TooLargeSize(*size, *limit))]
    TooLarge {
        /// The file's size, bytes (`None` when it grew past the limit while being read).
        size: Option<u64>,
        /// The limit, bytes.
        limit: u64,
    },
    /// Not UTF-8 text.
    #[error("not UTF-8 text (invalid byte at offset {offset})")]
    NotText {
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
}

/// The size part of [`InputError::TooLarge`]'s message.
struct TooLargeSize(Option<u64>, u64);

impl fmt::Display for TooLargeSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self(Some(size), limit) => write!(f, "{size} bytes; the limit is {limit} bytes"),
            Self(None, limit) => write!(f, "more than the limit of {limit} bytes"),
        }
    }
}

fn io(e: std::io::Error) -> InputError {
    InputError::Io {
        kind: e.kind(),
        message: e.to_string(),
    }
}

fn kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a directory"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

/// The bytes of the regular file `path`, at most `limit` of them.
///
/// # Errors
/// [`InputError`]: not readable, not a regular file, or larger than `limit`.
pub fn read_bytes(path: &Path, limit: u64) -> Result<Vec<u8>, InputError> {
    let file = std::fs::File::open(path).map_err(io)?;
    // The type and size of the file opened, not of the path (which may change meanwhile).
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(InputError::NotRegular(kind(&meta)));
    }
    if meta.len() > limit {
        return Err(InputError::TooLarge {
            size: Some(meta.len()),
            limit,
        });
    }
    // A file that grows while it is read is still cut at the limit.
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(InputError::TooLarge { size: None, limit });
    }
    Ok(bytes)
}

/// The UTF-8 text of the regular file `path`, at most `limit` bytes.
///
/// # Errors
/// As [`read_bytes`], or [`InputError::NotText`].
pub fn read_text(path: &Path, limit: u64) -> Result<String, InputError> {
    String::from_utf8(read_bytes(path, limit)?).map_err(|e| InputError::NotText {
        offset: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn devices_and_directories_are_refused_without_reading() {
        assert_eq!(
            read_text(Path::new("/dev/zero"), 100),
            Err(InputError::NotRegular("a character device"))
        );
        assert_eq!(
            read_text(Path::new("/"), 100),
            Err(InputError::NotRegular("a directory"))
        );
    }

    #[test]
    fn files_above_the_limit_are_refused_and_below_are_read() {
        let dir = std::env::temp_dir().join(format!("prototype-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.txt");
        std::fs::write(&p, "0123456789").unwrap();
        assert_eq!(read_text(&p, 10).unwrap(), "0123456789");
        assert_eq!(
            read_text(&p, 9),
            Err(InputError::TooLarge {
                size: Some(10),
                limit: 9
            })
        );
        std::fs::write(&p, b"ab\xffcd").unwrap();
        assert_eq!(read_text(&p, 10), Err(InputError::NotText { offset: 2 }));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
