//! Random access to a sample cache without reading it into memory: the records are
//! memory-mapped and decoded one at a time, so a training run over a corpus larger than the
//! machine's memory holds only the samples it is working on.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use memmap2::Mmap;

use crate::cache::{decode_sample, decode_split, open_verified, CacheHeader, HEADER_LEN};
use crate::error::DataError;
use crate::samples::Sample;
use crate::split::Split;

/// Records read between two releases of the mapped pages (see [`MappedCache::release`]). A
/// read fault can map the whole page-cache folio around it, up to 2 MB (Linux 6.18 here): with
/// random access 256 reads held 340 MB of the 1 GB corpus mapped in a training run, 16 hold
/// at most 32 MB. A release is one system call; the next read maps its folio again from the
/// page cache.
const RELEASE_EVERY: usize = 16;

/// A verified cache file, memory-mapped; [`MappedCache::get`] decodes one record.
#[derive(Debug)]
pub struct MappedCache {
    path: PathBuf,
    header: CacheHeader,
    map: Mmap,
    /// Records read so far, to release the mapped pages every [`RELEASE_EVERY`].
    reads: AtomicUsize,
}

impl MappedCache {
    /// Opens a cache with the checks of [`crate::SampleCacheReader::open`] (magic, version,
    /// length against the header, checksum: one sequential read of the file) and maps it.
    pub fn open(path: &Path) -> Result<Self, DataError> {
        let (input, header) = open_verified(path)?;
        let file = input.into_inner();
        // SAFETY: the mapping is read-only (the file is opened read-only and `Mmap` never hands
        // out a mutable view), and it maps the very file descriptor whose length and checksum
        // were just verified. The one thing that could change the bytes under it is a process
        // writing into or truncating this inode, and lanecast never does that to a finished
        // cache: `preprocess` (CacheWriter) writes a new cache to `PATH.partial` and renames it
        // over `PATH`, which gives `PATH` a new inode while this mapping keeps the old one.
        // Copying over a cache in place (`cp new.bin PATH`) or truncating it while a run reads
        // it is outside this promise: the run could see changed bytes or die of SIGBUS.
        let map = unsafe { Mmap::map(&file) }.map_err(|e| DataError::io(path, e))?;
        // The file could only have changed length between the check and the map by being
        // written in place: refuse it rather than read past its end.
        if map.len() as u64 != HEADER_LEN + header.count * header.record_len() as u64 {
            return Err(DataError::format(path, "changed while it was opened, open it again"));
        }
        Ok(Self { path: path.to_path_buf(), header, map, reads: AtomicUsize::new(0) })
    }

    /// The number of records.
    pub fn len(&self) -> usize {
        self.header.count as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn header(&self) -> CacheHeader {
        self.header
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The split of record `i`, from its split byte alone.
    pub fn split(&self, i: usize) -> Result<Split, DataError> {
        self.with_record(i, decode_split)
    }

    /// Record `i`, decoded.
    pub fn get(&self, i: usize) -> Result<Sample, DataError> {
        self.with_record(i, |raw| decode_sample(&self.header, raw))
    }

    /// The indices of the records of one split, in file order.
    pub fn indices(&self, split: Split) -> Result<Vec<usize>, DataError> {
        let mut out = Vec::new();
        for i in 0..self.len() {
            if self.split(i)? == split {
                out.push(i);
            }
        }
        Ok(out)
    }

    /// Byte range of record `i` in the mapping (None past the end).
    fn record_range(&self, i: usize) -> Option<std::ops::Range<usize>> {
        let len = self.header.record_len();
        let start = (i < self.len()).then(|| HEADER_LEN as usize + i * len)?;
        Some(start..start + len)
    }

    /// Runs `decode` on record `i` (a `None` is a bad record).
    fn with_record<T>(&self, i: usize, decode: impl FnOnce(&[u8]) -> Option<T>) -> Result<T, DataError> {
        let range = self.record_range(i).ok_or_else(|| {
            DataError::format(&self.path, format!("no record {i}: the cache holds {} samples", self.len()))
        })?;
        let value = self.map.get(range).and_then(decode);
        if self.reads.fetch_add(1, Ordering::Relaxed) % RELEASE_EVERY == RELEASE_EVERY - 1 {
            self.release();
        }
        value.ok_or_else(|| DataError::format(&self.path, format!("bad record {i}")))
    }

    /// Drops every page of the mapping from this process. Touched pages of a mapping count into
    /// its resident set until the kernel wants them back, and a read fault maps its neighbours
    /// too, so a pass over the cache would otherwise look like reading it all in (to `ps`,
    /// `time -v` and the OOM killer's score alike). The page cache keeps them for the next read.
    fn release(&self) {
        // SAFETY: MADV_DONTNEED on a shared, read-only file mapping only unmaps the pages; the
        // next access maps them again from the file, whose bytes have not changed (see `open`).
        // So a reference into the mapping, here or on another thread, reads the same bytes
        // before and after. It is only a hint for memory: an error changes nothing.
        #[cfg(unix)]
        let _ = unsafe { self.map.unchecked_advise(memmap2::UncheckedAdvice::DontNeed) };
    }
}
