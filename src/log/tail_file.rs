//! A file sink that keeps the MCAP file on disk complete at every commit.
//!
//! The MCAP writer (with seeking disabled and chunks buffered in memory) only appends and asks
//! for its position. This sink collects those appends in memory; a commit writes them, followed
//! by a provisional end of file, in one positioned write at the committed length. The
//! provisional end is a data-end record, a footer that announces no summary section (MCAP spec:
//! `summary_start = 0`) and the closing magic, so a reader sees a complete file that simply has
//! no index; the next commit starts where the provisional end starts and overwrites it.
//!
//! Because each commit writes at least as many bytes as the provisional end it replaces, the
//! file never holds stale bytes past its logical end.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;

/// MCAP magic bytes (spec: "Magic").
const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];
/// Opcode of the Data End record.
const OP_DATA_END: u8 = 0x0F;
/// Opcode of the Footer record.
const OP_FOOTER: u8 = 0x02;

/// Data End (crc 0 = not computed) + Footer (no summary, crc 0) + magic.
pub(crate) const PROVISIONAL_END: [u8; 50] = provisional_end();

const fn provisional_end() -> [u8; 50] {
    let mut out = [0_u8; 50];
    // Data End: opcode, length 4 (u64 LE), data_section_crc 0 (u32).
    out[0] = OP_DATA_END;
    out[1] = 4;
    // Footer at 13: opcode, length 20, summary_start 0, summary_offset_start 0, summary_crc 0.
    out[13] = OP_FOOTER;
    out[14] = 20;
    let mut i = 0;
    while i < MAGIC.len() {
        out[42 + i] = MAGIC[i];
        i += 1;
    }
    out
}

/// See the module documentation.
pub(crate) struct TailFile {
    file: File,
    pending: Vec<u8>,
    committed: u64,
    /// Whether the bytes past `committed` on disk are the provisional end.
    tail_on_disk: bool,
}

impl TailFile {
    pub(crate) fn new(file: File) -> Self {
        Self {
            file,
            pending: Vec::with_capacity(1 << 20),
            committed: 0,
            tail_on_disk: false,
        }
    }

    /// Writes the pending bytes at the committed length, followed by the provisional end when
    /// `provisional` is set, in one positioned write.
    pub(crate) fn commit(&mut self, provisional: bool) -> io::Result<()> {
        if self.pending.is_empty() && (self.tail_on_disk || !provisional) {
            return Ok(());
        }
        let data_len = self.pending.len();
        if provisional {
            self.pending.extend_from_slice(&PROVISIONAL_END);
        }
        let result = self.file.write_all_at(&self.pending, self.committed);
        self.pending.truncate(data_len);
        result?;
        self.committed += data_len as u64;
        self.pending.clear();
        self.tail_on_disk = provisional;
        Ok(())
    }

    /// Commits everything without a provisional end, cuts the file at its logical end and asks
    /// the OS to put it on disk. Returns the file's length.
    pub(crate) fn close(mut self) -> io::Result<u64> {
        self.commit(false)?;
        self.file.set_len(self.committed)?;
        self.file.sync_data()?;
        Ok(self.committed)
    }

    fn position(&self) -> u64 {
        self.committed + self.pending.len() as u64
    }
}

impl Write for TailFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.pending.extend_from_slice(buf);
        Ok(buf.len())
    }

    /// The MCAP writer's `flush()` closes the current chunk and then flushes its sink: that is
    /// the moment to make the file complete on disk.
    fn flush(&mut self) -> io::Result<()> {
        self.commit(true)
    }
}

impl Seek for TailFile {
    /// Only position queries are supported: the MCAP writer never seeks with seeking disabled.
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let here = self.position();
        match pos {
            SeekFrom::Current(0) | SeekFrom::End(0) => Ok(here),
            SeekFrom::Start(p) if p == here => Ok(here),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the run-log sink only appends",
            )),
        }
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.position())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn provisional_end_is_data_end_footer_magic() {
        // Hand-assembled from the MCAP spec: op 0x0F len 4 crc 0; op 0x02 len 20, 20 zero bytes;
        // magic "\x89MCAP0\r\n".
        let mut expected = vec![0x0F, 4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        expected.extend([0x02, 20, 0, 0, 0, 0, 0, 0, 0]);
        expected.extend([0; 20]);
        expected.extend(b"\x89MCAP0\r\n");
        assert_eq!(PROVISIONAL_END.to_vec(), expected);
    }

    #[test]
    fn commits_overwrite_the_provisional_end() {
        let dir = std::env::temp_dir().join(format!("fourbar-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.bin");
        let mut t = TailFile::new(File::create(&path).unwrap());
        t.write_all(b"abc").unwrap();
        assert_eq!(t.stream_position().unwrap(), 3);
        t.flush().unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(&on_disk[..3], b"abc");
        assert_eq!(&on_disk[3..], &PROVISIONAL_END[..]);
        t.write_all(b"defg").unwrap();
        t.flush().unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(&on_disk[..7], b"abcdefg");
        assert_eq!(on_disk.len(), 7 + PROVISIONAL_END.len());
        assert!(t.seek(SeekFrom::Start(0)).is_err());
        t.write_all(b"h").unwrap();
        assert_eq!(t.close().unwrap(), 8);
        assert_eq!(std::fs::read(&path).unwrap(), b"abcdefgh");
        std::fs::remove_dir_all(&dir).ok();
    }
}
