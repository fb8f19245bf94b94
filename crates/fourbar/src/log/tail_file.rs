//! A file sink that keeps the MCAP file on disk complete at every instant, also while a commit
//! is being written and when the process dies in the middle of one.
//!
//! The MCAP writer (with seeking disabled and chunks buffered in memory) only appends and asks
//! for its position. This sink collects those appends in memory; a commit puts them on disk,
//! followed by a provisional end: a data-end record, a footer that announces no summary section
//! (MCAP spec: `summary_start = 0`) and the closing magic. A reader therefore always sees a
//! complete file that simply has no index: a seeking reader finds the footer at the end of the
//! file and, without a summary, reads linearly from the start; a streaming reader reads records
//! up to the first footer and its magic and stops there.
//!
//! A commit must replace the provisional end it extends without a moment in which neither the
//! old nor the new end is intact. The kernel copies a write into the page cache page by page
//! and a fatal signal (or a full disk) can stop it between two pages, so only a write that stays
//! inside one 4 KiB page is all-or-nothing. With `c` the committed data length (where the old
//! data-end record starts) and `f` the place of the new footer, a commit writes:
//!
//! 1. the new footer and magic at `f`, past the old end (inside one page): the file now ends in
//!    a valid footer; the old data-end still leads streaming readers to the old footer;
//! 2. the old data-end's length field (8 bytes at `c + 1`, inside one page), so that its body
//!    spans everything up to `f`: streaming readers now skip from `c` straight to the new footer
//!    and the old footer has become padding;
//! 3. the new records and the new data-end record from `c + 13` up to `f`, inside that padding,
//!    which no reader looks at (any number of pages; an interruption leaves the file as it was
//!    after step 2);
//! 4. the first 13 bytes at `c` (inside one page): they turn the old data-end into the first new
//!    record, and the new records, data-end and footer become the file.
//!
//! The crc field of the old data-end (bytes 9..13) stays 0 until step 4, so even a reader that
//! checks the data-section crc accepts every intermediate state. Steps 2 and 4 need the 13 bytes
//! at `c` inside one page: a commit therefore stops at the last record boundary that satisfies
//! this for the next commit and keeps the remaining records for the next one (in practice only a
//! trailing message-index record, about one commit in 300). The new footer is placed at the
//! first position past both the new records and the old end where its 37 bytes fit in one page;
//! the data-end record is padded up to it. The file only grows until [`TailFile::close`], which
//! writes the real summary and footer the same way (the provisional footer goes past their end)
//! and then cuts the file at its logical end, one atomic truncation.
//!
//! The file itself is created under a temporary name and renamed into place after the first
//! commit, so the path never names an empty or half-written file.
//!
//! Hand-written because the MCAP libraries write either a finished file or a file without an
//! end; none keeps a valid end on disk while appending.

use std::fs::{File, OpenOptions};
use std::io::{self, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// MCAP magic bytes (spec: "Magic").
const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];
/// Opcode of the Data End record.
const OP_DATA_END: u8 = 0x0F;
/// Opcode of the Footer record.
const OP_FOOTER: u8 = 0x02;
/// Record header: opcode (1) + length (u64).
const RECORD_HEADER: u64 = 9;
/// Data End record without padding: header + data_section_crc (u32).
const DATA_END_LEN: u64 = RECORD_HEADER + 4;
/// The bytes at the committed length that one write must change atomically (see step 4).
const FLIP_LEN: u64 = DATA_END_LEN;
/// Page size the atomicity argument rests on: the kernel copies writes in whole pages (or larger
/// folios, which are multiples of it), so a write inside one 4 KiB-aligned block is never split.
const PAGE: u64 = 4096;

/// Footer (no summary, crc 0) + magic.
pub(crate) const FOOTER_AND_MAGIC: [u8; 37] = footer_and_magic();

const fn footer_and_magic() -> [u8; 37] {
    let mut out = [0_u8; 37];
    // Footer: opcode, length 20 (u64 LE), summary_start 0, summary_offset_start 0, summary_crc 0.
    out[0] = OP_FOOTER;
    out[1] = 20;
    let mut i = 0;
    while i < MAGIC.len() {
        out[29 + i] = MAGIC[i];
        i += 1;
    }
    out
}

/// Whether `len` bytes at `at` lie inside one page.
fn in_one_page(at: u64, len: u64) -> bool {
    at % PAGE + len <= PAGE
}

/// The first position at or after `at` where the footer and magic fit inside one page.
fn footer_place(at: u64) -> u64 {
    if in_one_page(at, FOOTER_AND_MAGIC.len() as u64) {
        at
    } else {
        at.next_multiple_of(PAGE)
    }
}

/// A data-end record (crc 0) whose body is padded with zeros so that it ends at `end`.
fn padded_data_end(start: u64, end: u64, out: &mut Vec<u8>) {
    let body = end - start - RECORD_HEADER;
    out.push(OP_DATA_END);
    out.extend_from_slice(&body.to_le_bytes());
    out.resize(out.len() + usize::try_from(body).unwrap_or(usize::MAX), 0);
}

/// One step of a commit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Op {
    /// Write these bytes at this offset.
    Write(u64, Vec<u8>),
    /// Cut (or extend) the file to this length.
    SetLen(u64),
}

/// Where the file is on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Ending {
    /// Where the footer and magic of the on-disk end start; the data-end record at the committed
    /// length reaches up to here.
    footer: u64,
}

impl Ending {
    /// Length of the file on disk.
    fn file_len(self) -> u64 {
        self.footer + FOOTER_AND_MAGIC.len() as u64
    }
}

/// The planning half of [`TailFile`], free of I/O so that tests can replay every intermediate
/// state of a commit.
#[derive(Debug, Default)]
pub(crate) struct Planner {
    /// Bytes of MCAP data on disk (the writer's records, without the provisional end).
    committed: u64,
    /// The provisional end on disk, if any.
    ending: Option<Ending>,
    /// The largest buffer of the last commit, reused for the next one's records: a commit of a
    /// multi-MB chunk then touches no fresh memory (no page faults, no second copy).
    scratch: Vec<u8>,
}

impl Planner {
    /// The longest prefix of `pending` (which starts at the committed length) made of whole
    /// records after which the next commit's 13-byte flip stays inside one page. At the start of
    /// the file the leading magic counts as one piece.
    fn committable(&self, pending: &[u8]) -> usize {
        let mut pos = if self.committed == 0 && pending.starts_with(&MAGIC) {
            MAGIC.len()
        } else {
            0
        };
        let mut best = 0;
        loop {
            if pos > 0 && in_one_page(self.committed + pos as u64, FLIP_LEN) {
                best = pos;
            }
            let Some(header) = pending.get(pos..pos + RECORD_HEADER as usize) else {
                break;
            };
            let mut len = [0_u8; 8];
            len.copy_from_slice(&header[1..]);
            let next = u64::from_le_bytes(len)
                .checked_add(RECORD_HEADER)
                .and_then(|n| usize::try_from(n).ok())
                .and_then(|n| n.checked_add(pos));
            match next {
                Some(next) if next <= pending.len() => pos = next,
                _ => break,
            }
        }
        best
    }

    /// Plans committing `data` (whole records starting at the committed length). `last`: the
    /// data ends in the real footer and magic; the file is cut after it. Otherwise a provisional
    /// end follows the data.
    fn plan(&mut self, data: &[u8], last: bool) -> Vec<Op> {
        let c = self.committed;
        let q = c + data.len() as u64;
        let old_len = self.ending.map_or(0, Ending::file_len);
        // The footer goes past the new data (after a data-end record unless last) and past the
        // old end, so that writing it disturbs nothing a reader looks at.
        let min_footer = if last { q } else { q + DATA_END_LEN };
        let f = footer_place(min_footer.max(old_len));
        let mut body = std::mem::take(&mut self.scratch);
        body.clear();
        body.reserve(usize::try_from(f - c).unwrap_or(0));
        body.extend_from_slice(data);
        if !last {
            padded_data_end(q, f, &mut body);
        }
        let mut ops = Vec::with_capacity(5);
        match self.ending {
            None => {
                // A fresh file no reader sees yet (it is renamed into place afterwards).
                body.resize(usize::try_from(f - c).unwrap_or(0), 0);
                body.extend_from_slice(&FOOTER_AND_MAGIC);
                ops.push(Op::Write(c, body));
            }
            Some(_) => {
                let flip = body.len().min(FLIP_LEN as usize);
                ops.push(Op::Write(f, FOOTER_AND_MAGIC.to_vec()));
                ops.push(Op::Write(
                    c + 1,
                    (f - c - RECORD_HEADER).to_le_bytes().to_vec(),
                ));
                let head = body[..flip].to_vec();
                // The rest stays in its buffer (moved down in place, not copied out).
                body.drain(..flip);
                if !body.is_empty() {
                    ops.push(Op::Write(c + FLIP_LEN, body));
                }
                ops.push(Op::Write(c, head));
            }
        }
        if last {
            ops.push(Op::SetLen(q));
            self.ending = None;
        } else {
            self.ending = Some(Ending { footer: f });
        }
        self.committed = q;
        ops
    }

    /// Keeps the largest buffer of a carried-out plan for the next one.
    fn recycle(&mut self, ops: Vec<Op>) {
        let largest = ops
            .into_iter()
            .filter_map(|op| match op {
                Op::Write(_, bytes) => Some(bytes),
                Op::SetLen(_) => None,
            })
            .max_by_key(Vec::capacity);
        if let Some(bytes) = largest
            && bytes.capacity() > self.scratch.capacity()
        {
            self.scratch = bytes;
        }
    }
}

/// `write_all_at` in pieces that end at page boundaries, pausing before each (crash tests).
fn slow_write(file: &File, bytes: &[u8], at: u64, pause: std::time::Duration) -> io::Result<()> {
    let mut done = 0;
    while done < bytes.len() {
        let here = at + done as u64;
        let room = usize::try_from((here / PAGE + 1) * PAGE - here).unwrap_or(usize::MAX);
        let n = room.min(bytes.len() - done);
        std::thread::sleep(pause);
        file.write_all_at(&bytes[done..done + n], here)?;
        done += n;
    }
    Ok(())
}

/// See the module documentation.
pub(crate) struct TailFile {
    file: File,
    /// The temporary name and the final path, until the first commit renames the file.
    rename: Option<(PathBuf, PathBuf)>,
    pending: Vec<u8>,
    planner: Planner,
    /// A write failed: nothing more is written, so the last complete end stays in place.
    failed: Option<(io::ErrorKind, String)>,
    /// The crash-test hook of `LoggerOptions::slow_writes`.
    slow: Option<std::time::Duration>,
    /// `LoggerOptions::sync_on_close`: [`TailFile::close`] waits for the disk.
    pub(crate) sync_on_close: bool,
}

impl TailFile {
    /// Creates the file under a temporary name next to `path`; the first commit renames it to
    /// `path` (replacing any file there).
    pub(crate) fn create(path: &Path, slow: Option<std::time::Duration>) -> io::Result<Self> {
        let name = path
            .file_name()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.partial", std::process::id()));
        let tmp = path.with_file_name(tmp_name);
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)?;
        Ok(Self {
            file,
            rename: Some((tmp, path.to_path_buf())),
            pending: Vec::with_capacity(1 << 20),
            planner: Planner::default(),
            failed: None,
            slow,
            sync_on_close: true,
        })
    }

    fn check_failed(&self) -> io::Result<()> {
        match &self.failed {
            Some((kind, message)) => Err(io::Error::new(
                *kind,
                format!("an earlier write failed: {message}"),
            )),
            None => Ok(()),
        }
    }

    fn run(&mut self, ops: &[Op]) -> io::Result<()> {
        for op in ops {
            let result = match (op, self.slow) {
                (Op::Write(at, bytes), None) => self.file.write_all_at(bytes, *at),
                (Op::Write(at, bytes), Some(pause)) => slow_write(&self.file, bytes, *at, pause),
                (Op::SetLen(len), pause) => {
                    if let Some(pause) = pause {
                        std::thread::sleep(pause);
                    }
                    self.file.set_len(*len)
                }
            };
            if let Err(e) = result {
                self.failed = Some((e.kind(), e.to_string()));
                return Err(e);
            }
        }
        if let Some((tmp, path)) = self.rename.take() {
            if let Err(e) = std::fs::rename(&tmp, &path) {
                self.failed = Some((e.kind(), e.to_string()));
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
        }
        Ok(())
    }

    /// Writes the pending records that can be committed now (see the module documentation),
    /// followed by a provisional end.
    pub(crate) fn commit(&mut self) -> io::Result<()> {
        self.check_failed()?;
        let n = self.planner.committable(&self.pending);
        if n == 0 && self.planner.ending.is_some() {
            return Ok(());
        }
        let ops = self.planner.plan(&self.pending[..n], false);
        self.run(&ops)?;
        self.planner.recycle(ops);
        self.pending.drain(..n);
        Ok(())
    }

    /// Commits everything (the writer's summary, footer and magic last) without a provisional
    /// end, cuts the file at its logical end and, with `sync_on_close`, asks the OS to put it on
    /// disk. Returns the file's length.
    pub(crate) fn close(mut self) -> io::Result<u64> {
        self.check_failed()?;
        let ops = self.planner.plan(&self.pending, true);
        self.run(&ops)?;
        self.pending.clear();
        if self.sync_on_close {
            self.file.sync_data()?;
        }
        Ok(self.planner.committed)
    }

    fn position(&self) -> u64 {
        self.planner.committed + self.pending.len() as u64
    }
}

impl Drop for TailFile {
    /// A file never renamed into place (its first commit failed) is removed.
    fn drop(&mut self) {
        if let Some((tmp, _)) = self.rename.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

impl Write for TailFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.check_failed()?;
        self.pending.extend_from_slice(buf);
        Ok(buf.len())
    }

    /// The MCAP writer's `flush()` closes the current chunk and then flushes its sink: that is
    /// the moment to make the file complete on disk.
    fn flush(&mut self) -> io::Result<()> {
        self.commit()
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
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    #[test]
    fn footer_and_magic_follow_the_spec() {
        // Hand-assembled from the MCAP spec: op 0x02 len 20, 20 zero bytes; "\x89MCAP0\r\n".
        let mut expected = vec![0x02, 20, 0, 0, 0, 0, 0, 0, 0];
        expected.extend([0; 20]);
        expected.extend(b"\x89MCAP0\r\n");
        assert_eq!(FOOTER_AND_MAGIC.to_vec(), expected);
    }

    /// A record of `len` body bytes with opcode 0x80 (private, ignored by readers).
    fn record(len: usize, fill: u8) -> Vec<u8> {
        let mut r = vec![0x80];
        r.extend_from_slice(&(len as u64).to_le_bytes());
        r.extend(std::iter::repeat_n(fill, len));
        r
    }

    /// Checks an image as the two kinds of reader see it, independently of the code above:
    /// the streaming view (records from after the magic up to a data-end, a footer and the
    /// magic) and the seeking view (footer and magic in the last 37 bytes). Returns the records
    /// the streaming view passes before the data-end.
    fn check_image(image: &[u8]) -> Result<Vec<Vec<u8>>, String> {
        if image.len() < 8 + 37 || image[..8] != MAGIC {
            return Err("no leading magic".into());
        }
        let tail = &image[image.len() - 37..];
        if tail[0] != OP_FOOTER || tail[1..9] != 20_u64.to_le_bytes() || tail[29..] != MAGIC {
            return Err("no footer and magic at the end".into());
        }
        let u64_at = |at: usize| u64::from_le_bytes(image[at..at + 8].try_into().unwrap());
        let mut pos = 8;
        let mut records = Vec::new();
        loop {
            let Some(&op) = image.get(pos) else {
                return Err(format!("ends inside the records at {pos}"));
            };
            if pos + 9 > image.len() {
                return Err(format!("cut record header at {pos}"));
            }
            let len = usize::try_from(u64_at(pos + 1)).unwrap();
            let end = pos + 9 + len;
            if end > image.len() {
                return Err(format!("record at {pos} runs past the end"));
            }
            if op == OP_DATA_END {
                if len < 4 || image[pos + 9..pos + 13] != [0; 4] {
                    return Err(format!("bad data end at {pos}"));
                }
                let footer = &image[end..];
                if footer.len() < 37
                    || footer[0] != OP_FOOTER
                    || footer[1..9] != 20_u64.to_le_bytes()
                    || footer[29..37] != MAGIC
                {
                    return Err(format!("no footer after the data end at {pos}"));
                }
                return Ok(records);
            }
            if op != 0x80 {
                return Err(format!("unexpected opcode {op:#x} at {pos}"));
            }
            records.push(image[pos..end].to_vec());
            pos = end;
        }
    }

    /// Applies `ops` to `image`, calling `seen` with the image after every write and after every
    /// page-sized prefix of a write that spans pages (where the kernel may stop it).
    fn replay(image: &mut Vec<u8>, ops: &[Op], seen: &mut dyn FnMut(&[u8])) {
        for op in ops {
            match op {
                Op::Write(at, bytes) => {
                    let at = *at as usize;
                    let end = at + bytes.len();
                    let mut cut = at;
                    loop {
                        let next = ((cut / PAGE as usize) + 1) * PAGE as usize;
                        cut = next.min(end);
                        if image.len() < cut {
                            image.resize(cut, 0);
                        }
                        image[at..cut].copy_from_slice(&bytes[..cut - at]);
                        seen(image);
                        if cut == end {
                            break;
                        }
                    }
                }
                Op::SetLen(len) => {
                    image.resize(*len as usize, 0);
                    seen(image);
                }
            }
        }
    }

    /// Commits of many sizes and alignments, replayed with every interruption the kernel allows:
    /// every intermediate image is a complete file holding either the old or the new records.
    #[test]
    fn every_intermediate_state_is_a_complete_file() {
        let mut lengths = Vec::new();
        // Sizes around the page size and the flip, and small ones.
        for n in [
            0, 1, 3, 4, 5, 12, 13, 14, 27, 28, 29, 36, 37, 38, 50, 100, 4000, 4096, 9000,
        ] {
            lengths.push(n);
        }
        let mut seed = 0x2545_f491_u64;
        for _ in 0..400 {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            lengths.push(((seed >> 33) % 5000) as usize);
        }
        let mut planner = Planner::default();
        let mut image = Vec::new();
        let mut pending = MAGIC.to_vec();
        let mut written: Vec<Vec<u8>> = Vec::new();
        let mut states = 0_u64;
        let mut held_back = 0;
        for (i, &n) in lengths.iter().enumerate() {
            // Every 7th record ends 6 bytes before a page boundary, where no flip may start.
            let n = if i % 7 == 0 {
                let end = planner.committed as usize + pending.len() + 9;
                (PAGE as usize - 6 + PAGE as usize - end % PAGE as usize) % PAGE as usize
            } else {
                n
            };
            let r = record(n, i as u8);
            pending.extend_from_slice(&r);
            // Sometimes two records per commit.
            if i % 3 == 1 {
                continue;
            }
            let k = planner.committable(&pending);
            if k == 0 {
                held_back += 1;
                continue;
            }
            if k < pending.len() {
                held_back += 1;
            }
            let before = written.clone();
            let mut after = before.clone();
            let mut pos = if image.is_empty() { 8 } else { 0 };
            while pos < k {
                let len = usize::try_from(u64::from_le_bytes(
                    pending[pos + 1..pos + 9].try_into().unwrap(),
                ))
                .unwrap();
                after.push(pending[pos..pos + 9 + len].to_vec());
                pos += 9 + len;
            }
            let first = image.is_empty();
            let ops = planner.plan(&pending[..k], false);
            let mut check = |img: &[u8]| {
                states += 1;
                if first && img.len() < ops_len(&ops) {
                    // The first commit goes to a file no one sees before it is renamed.
                    return;
                }
                match check_image(img) {
                    Ok(records) => assert!(
                        records == before || records == after,
                        "commit {i}: neither the old nor the new records"
                    ),
                    Err(e) => panic!("commit {i} (record of {n} bytes): {e}"),
                }
            };
            replay(&mut image, &ops, &mut check);
            assert_eq!(check_image(&image).unwrap(), after);
            written = after;
            pending.drain(..k);
            // The next commit's flip stays inside one page.
            assert!(in_one_page(planner.committed, FLIP_LEN));
        }
        assert!(states > 1000, "{states} states checked");
        assert!(held_back > 0, "the alignment rule was exercised");

        // The last commit: the data ends in its own data end, footer and magic; the file is cut
        // after them, and before the cut the provisional footer keeps the file complete.
        let mut last = pending.clone();
        last.extend_from_slice(&record(7, 0xAA));
        last.push(OP_DATA_END);
        last.extend_from_slice(&4_u64.to_le_bytes());
        last.extend_from_slice(&[0; 4]);
        last.extend_from_slice(&FOOTER_AND_MAGIC);
        let ops = planner.plan(&last, true);
        let mut n_states = 0;
        replay(&mut image, &ops, &mut |img| {
            n_states += 1;
            check_image(img).unwrap();
        });
        assert!(n_states >= 4);
        let end = image.len();
        assert_eq!(&image[end - 37..], &FOOTER_AND_MAGIC[..]);
        assert_eq!(&image[end - last.len()..], &last[..]);
    }

    fn ops_len(ops: &[Op]) -> usize {
        ops.iter()
            .map(|op| match op {
                Op::Write(at, b) => *at as usize + b.len(),
                Op::SetLen(n) => *n as usize,
            })
            .max()
            .unwrap_or(0)
    }

    #[test]
    fn commits_keep_a_provisional_end_and_close_cuts_it() {
        let dir = std::env::temp_dir().join(format!("fourbar-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let mut t = TailFile::create(&path, None).unwrap();
        let mut data = MAGIC.to_vec();
        data.extend(record(3, 1));
        t.write_all(&data).unwrap();
        assert_eq!(t.stream_position().unwrap(), data.len() as u64);
        assert!(!path.exists(), "renamed into place at the first commit");
        t.flush().unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(check_image(&on_disk).unwrap(), vec![record(3, 1)]);
        t.write_all(&record(4, 2)).unwrap();
        t.flush().unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(
            check_image(&on_disk).unwrap(),
            vec![record(3, 1), record(4, 2)]
        );
        assert!(t.seek(SeekFrom::Start(0)).is_err());
        t.write_all(b"h").unwrap();
        let len = t.close().unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(len, on_disk.len() as u64);
        assert!(on_disk.ends_with(b"h"));
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            1,
            "no stray files"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
