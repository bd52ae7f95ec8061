//! Compact binary sample cache, little endian, fixed-size records.
//!
//! Header (48 bytes): magic `LNCSAMPL`, version u32, T u32, F u32, nodes u32, features u32,
//! dt f32, count u64, CRC-32 (IEEE) of all record bytes u32, reserved u32 (0). The writer
//! writes to `PATH.partial` and renames it to `PATH` once complete, so an interrupted run
//! never leaves a cache that looks whole; the reader checks the length and the checksum before
//! it hands out a sample, so a truncated or corrupted cache is refused. Record: recording u32, target u32, frame i64, split u8, ids 9 x u32, per node
//! (length f32, width f32, class u8), per step of T + F (presence mask u16 with bit n for node
//! n, then x, y, vx, vy f32 per node, zero where absent), lateral F x u8, longitudinal F x u8.
//! Length, width and class are stored once per node: a slot keeps its vehicle.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::DataError;
use crate::labels::{Lateral, Longitudinal};
use crate::samples::{feature, NodeStates, Sample, SampleConfig, FEATURES};
use crate::split::Split;
use crate::N_NODES;

pub const MAGIC: [u8; 8] = *b"LNCSAMPL";
pub const VERSION: u32 = 2;
pub(crate) const HEADER_LEN: u64 = 48;
/// Where the split byte sits in a record: after recording u32, target u32 and frame i64.
const SPLIT_OFFSET: usize = 16;
/// Most history or future steps a cache may declare (the model uses 16 and 25): a header past
/// it is damaged, and its record length would overflow.
const MAX_STEPS: u32 = 1000;

/// The versioned header of a cache file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CacheHeader {
    pub version: u32,
    pub history: u32,
    pub future: u32,
    pub dt: f32,
    pub count: u64,
    /// CRC-32 of every record byte in file order.
    pub checksum: u32,
}

impl CacheHeader {
    /// Bytes per sample record.
    pub fn record_len(&self) -> usize {
        let steps = (self.history + self.future) as usize;
        17 + 4 * N_NODES + 9 * N_NODES + steps * (2 + 16 * N_NODES) + 2 * self.future as usize
    }

    fn encode(&self) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        for v in [self.version, self.history, self.future, N_NODES as u32, FEATURES as u32] {
            b.extend(v.to_le_bytes());
        }
        b.extend(self.dt.to_le_bytes());
        b.extend(self.count.to_le_bytes());
        b.extend(self.checksum.to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b
    }
}

/// The temporary file a cache (or a simulated recording's file) is written to before it is
/// renamed into place.
pub(crate) fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

/// Streams samples into a cache file; `finish` writes the count into the header.
#[derive(Debug)]
pub struct CacheWriter {
    path: PathBuf,
    partial: PathBuf,
    out: BufWriter<File>,
    header: CacheHeader,
    crc: crc32fast::Hasher,
    buf: Vec<u8>,
}

impl CacheWriter {
    /// Starts `PATH.partial`; [`CacheWriter::finish`] renames it to `path`.
    pub fn create(path: &Path, cfg: &SampleConfig) -> Result<Self, DataError> {
        let partial = partial_path(path);
        let file = File::create(&partial).map_err(|e| DataError::io(&partial, e))?;
        let header = CacheHeader {
            version: VERSION,
            history: cfg.history as u32,
            future: cfg.future as u32,
            dt: cfg.dt,
            count: 0,
            checksum: 0,
        };
        let mut out = BufWriter::with_capacity(1 << 20, file);
        out.write_all(&header.encode()).map_err(|e| DataError::io(&partial, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            partial,
            out,
            header,
            crc: crc32fast::Hasher::new(),
            buf: Vec::with_capacity(header.record_len()),
        })
    }

    pub fn push(&mut self, s: &Sample) -> Result<(), DataError> {
        let (h, f) = (self.header.history as usize, self.header.future as usize);
        if s.history.len() != h || s.future.len() != f || s.lateral.len() != f {
            return Err(DataError::format(
                &self.path,
                format!("sample shape does not match the cache header (T = {h}, F = {f})"),
            ));
        }
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        encode_sample(s, &mut buf);
        let pushed = self.push_encoded(&buf);
        self.buf = buf;
        pushed
    }

    /// Appends records encoded by [`encode_record`] for this cache's T and F.
    pub fn push_encoded(&mut self, records: &[u8]) -> Result<(), DataError> {
        let len = self.header.record_len();
        if !records.len().is_multiple_of(len) {
            return Err(DataError::format(
                &self.path,
                format!("{} bytes are not whole {len}-byte records", records.len()),
            ));
        }
        self.out.write_all(records).map_err(|e| DataError::io(&self.partial, e))?;
        self.crc.update(records);
        self.header.count += (records.len() / len) as u64;
        Ok(())
    }

    pub fn count(&self) -> u64 {
        self.header.count
    }

    /// Writes the final count and checksum, syncs and renames the file into place; returns
    /// the header. On failure the partial file is removed, so a failed run leaves nothing behind.
    pub fn finish(mut self) -> Result<CacheHeader, DataError> {
        let partial = self.partial.clone();
        self.header.checksum = self.crc.clone().finalize();
        let header = self.header;
        let done = Self::complete(self.out, &header, &partial)
            .and_then(|()| std::fs::rename(&partial, &self.path).map_err(|e| DataError::io(&self.path, e)));
        if done.is_err() {
            let _ = std::fs::remove_file(&partial);
        }
        done.map(|()| header)
    }

    fn complete(out: BufWriter<File>, header: &CacheHeader, partial: &Path) -> Result<(), DataError> {
        let io = |e| DataError::io(partial, e);
        let mut file = out.into_inner().map_err(|e| io(e.into_error()))?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        file.write_all(&header.encode()).map_err(io)?;
        file.sync_all().map_err(io)
    }

    /// Drops the unfinished file (a failed run leaves nothing behind).
    pub fn abandon(self) {
        drop(self.out);
        let _ = std::fs::remove_file(&self.partial);
    }
}

/// Encodes one sample as a cache record (T and F of the sample) and appends it to `out`: for
/// workers that encode in parallel and hand whole records to [`CacheWriter::push_encoded`].
pub fn encode_record(s: &Sample, out: &mut Vec<u8>) {
    encode_sample(s, out);
}

fn encode_sample(s: &Sample, b: &mut Vec<u8>) {
    b.extend(s.recording.to_le_bytes());
    b.extend(s.target.to_le_bytes());
    b.extend(s.frame.to_le_bytes());
    b.push(s.split as u8);
    s.ids.iter().for_each(|id| b.extend(id.to_le_bytes()));
    let statics = node_statics(s);
    for [len, wid, class] in statics {
        b.extend(len.to_le_bytes());
        b.extend(wid.to_le_bytes());
        b.push(class as u8);
    }
    for states in s.history.iter().chain(&s.future) {
        let mask =
            (0..N_NODES).filter(|&n| states[n][feature::PRESENT] > 0.5).fold(0u16, |m, n| m | (1 << n));
        b.extend(mask.to_le_bytes());
        for node in states {
            for v in &node[..4] {
                b.extend(v.to_le_bytes());
            }
        }
    }
    b.extend(s.lateral.iter().map(|l| *l as u8));
    b.extend(s.longitudinal.iter().map(|l| *l as u8));
}

/// Length, width, class per node from the first step where it is present.
fn node_statics(s: &Sample) -> [[f32; 3]; N_NODES] {
    let mut out = [[0.0; 3]; N_NODES];
    for (n, o) in out.iter_mut().enumerate() {
        if let Some(st) = s.history.iter().chain(&s.future).find(|st| st[n][feature::PRESENT] > 0.5) {
            *o = [st[n][feature::LENGTH], st[n][feature::WIDTH], st[n][feature::CLASS]];
        }
    }
    out
}

/// Reads a cache file sample by sample.
#[derive(Debug)]
pub struct SampleCacheReader {
    path: PathBuf,
    input: BufReader<File>,
    header: CacheHeader,
    read: u64,
    buf: Vec<u8>,
}

impl SampleCacheReader {
    /// Opens a cache after checking its length against the header and its checksum (one
    /// sequential read of the file): a corrupted or truncated cache is an error here.
    pub fn open(path: &Path) -> Result<Self, DataError> {
        let (mut input, header) = open_verified(path)?;
        input.seek(SeekFrom::Start(HEADER_LEN)).map_err(|e| DataError::io(path, e))?;
        Ok(Self { path: path.to_path_buf(), input, header, read: 0, buf: vec![0; header.record_len()] })
    }

    pub fn header(&self) -> CacheHeader {
        self.header
    }

    fn next_sample(&mut self) -> Result<Sample, DataError> {
        self.input.read_exact(&mut self.buf).map_err(|_| {
            DataError::format(
                &self.path,
                format!(
                    "truncated: header says {} samples, record {} is incomplete",
                    self.header.count, self.read
                ),
            )
        })?;
        self.read += 1;
        decode_sample(&self.header, &self.buf)
            .ok_or_else(|| DataError::format(&self.path, format!("bad record {}", self.read - 1)))
    }
}

impl Iterator for SampleCacheReader {
    type Item = Result<Sample, DataError>;

    fn next(&mut self) -> Option<Self::Item> {
        (self.read < self.header.count).then(|| self.next_sample())
    }
}

/// A whole cache in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleCache {
    pub header: CacheHeader,
    pub samples: Vec<Sample>,
}

impl SampleCache {
    pub fn read(path: &Path) -> Result<Self, DataError> {
        let reader = SampleCacheReader::open(path)?;
        let header = reader.header();
        let samples = reader.collect::<Result<Vec<_>, _>>()?;
        Ok(Self { header, samples })
    }
}

/// Opens a cache and checks its header, its length and its checksum; the reader is left at
/// the end of the file. Shared by [`SampleCacheReader`] and [`crate::mapped::MappedCache`].
pub(crate) fn open_verified(path: &Path) -> Result<(BufReader<File>, CacheHeader), DataError> {
    let file = File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut input = BufReader::with_capacity(1 << 20, file);
    let mut raw = [0u8; HEADER_LEN as usize];
    input
        .read_exact(&mut raw)
        .map_err(|_| DataError::format(path, "too short for a lanecast sample cache"))?;
    let header = decode_header(path, &raw)?;
    verify(path, &mut input, &header)?;
    Ok((input, header))
}

/// Length and checksum of the records after the header.
fn verify(path: &Path, input: &mut BufReader<File>, h: &CacheHeader) -> Result<(), DataError> {
    let expected = h.count.checked_mul(h.record_len() as u64).and_then(|n| n.checked_add(HEADER_LEN));
    let actual = input.get_ref().metadata().map_err(|e| DataError::io(path, e))?.len();
    if expected != Some(actual) {
        return Err(DataError::format(
            path,
            format!(
                "{actual} bytes, but the header promises {} samples of {} bytes: truncated or not a finished cache, re-run preprocess",
                h.count,
                h.record_len()
            ),
        ));
    }
    let mut crc = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = input.read(&mut buf).map_err(|e| DataError::io(path, e))?;
        if n == 0 {
            break;
        }
        crc.update(&buf[..n]);
    }
    let sum = crc.finalize();
    if sum != h.checksum {
        return Err(DataError::format(
            path,
            format!("checksum mismatch (header {:08x}, records {sum:08x}): the cache is corrupted, re-run preprocess", h.checksum),
        ));
    }
    Ok(())
}

fn decode_header(path: &Path, raw: &[u8]) -> Result<CacheHeader, DataError> {
    if raw[..8] != MAGIC {
        return Err(DataError::format(path, "not a lanecast sample cache (bad magic)"));
    }
    let mut c = Cursor(&raw[8..]);
    let version = c.u32().unwrap_or(0);
    if version != VERSION {
        return Err(DataError::format(
            path,
            format!("cache version {version}, this build reads version {VERSION}: re-run preprocess"),
        ));
    }
    let (history, future, nodes, features) = (c.u32(), c.u32(), c.u32(), c.u32());
    let (dt, count, checksum) = (c.f32(), c.u64(), c.u32());
    match (history, future, nodes, features, dt, count, checksum) {
        (Some(history), Some(future), Some(n), Some(f), Some(dt), Some(count), Some(checksum))
            if n as usize == N_NODES && f as usize == FEATURES =>
        {
            let steps = 1..=MAX_STEPS;
            if !steps.contains(&history) || !steps.contains(&future) {
                return Err(DataError::format(
                    path,
                    format!("cache header: {history} history and {future} future steps, each must be 1-{MAX_STEPS}"),
                ));
            }
            if !(dt.is_finite() && dt > 0.0) {
                return Err(DataError::format(
                    path,
                    format!("cache header: step dt = {dt} s, not a positive time"),
                ));
            }
            Ok(CacheHeader { version, history, future, dt, count, checksum })
        }
        _ => Err(DataError::format(path, "bad cache header")),
    }
}

/// The split of a record, read without decoding the rest of it.
pub(crate) fn decode_split(raw: &[u8]) -> Option<Split> {
    raw.get(SPLIT_OFFSET).copied().and_then(Split::from_index)
}

pub(crate) fn decode_sample(h: &CacheHeader, raw: &[u8]) -> Option<Sample> {
    let mut c = Cursor(raw);
    let recording = c.u32()?;
    let target = c.u32()?;
    let frame = c.u64()? as i64;
    let split = Split::from_index(c.u8()?)?;
    let mut ids = [0u32; N_NODES];
    for id in &mut ids {
        *id = c.u32()?;
    }
    let mut statics = [[0.0f32; 3]; N_NODES];
    for s in &mut statics {
        *s = [c.f32()?, c.f32()?, c.u8()? as f32];
    }
    let mut steps = Vec::with_capacity((h.history + h.future) as usize);
    for _ in 0..h.history + h.future {
        let mask = c.u16()?;
        let mut states: NodeStates = [[0.0; FEATURES]; N_NODES];
        for (n, node) in states.iter_mut().enumerate() {
            let xy = [c.f32()?, c.f32()?, c.f32()?, c.f32()?];
            if mask & (1 << n) != 0 {
                let [len, wid, class] = statics[n];
                *node = [xy[0], xy[1], xy[2], xy[3], len, wid, class, 1.0];
            }
        }
        steps.push(states);
    }
    let future = steps.split_off(h.history as usize);
    let mut lateral = Vec::with_capacity(h.future as usize);
    for _ in 0..h.future {
        lateral.push(Lateral::from_index(c.u8()?)?);
    }
    let mut longitudinal = Vec::with_capacity(h.future as usize);
    for _ in 0..h.future {
        longitudinal.push(Longitudinal::from_index(c.u8()?)?);
    }
    Some(Sample { recording, target, frame, split, ids, history: steps, future, lateral, longitudinal })
}

struct Cursor<'a>(&'a [u8]);

impl Cursor<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.0.split_first_chunk::<N>()?;
        self.0 = rest;
        Some(*head)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    fn u16(&mut self) -> Option<u16> {
        self.take().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Option<u64> {
        self.take().map(u64::from_le_bytes)
    }
    fn f32(&mut self) -> Option<f32> {
        self.take().map(f32::from_le_bytes)
    }
}
