//! A lazy, bounds-checked linear scan of the records of one memory-mapped MCAP file.
//!
//! Records are parsed by hand from the mapped bytes (schemas, channels, message headers and
//! uncompressed chunks are read in place); zstd and lz4 chunks are decompressed one at a time
//! with the `mcap` crate's sans-I/O reader, so memory stays at one chunk however long the file.
//!
//! A file that ends early (recorder killed) is read up to its last complete message, even
//! inside an uncompressed chunk that was cut, and the cut is reported in
//! [`McapScanner::warnings`]; malformed records are errors. The summary section is not needed.

use std::collections::{HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use memmap2::Mmap;

use crate::error::{Error, Result};

/// MCAP magic bytes (start and end of a file).
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_FOOTER: u8 = 0x02;
const OP_DATA_END: u8 = 0x0F;

/// Largest decompressed chunk accepted (a corrupt size must not allocate without bound).
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// A channel with its schema, as declared in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id within its file.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Message encoding (`cdr`, `protobuf`, ...).
    pub message_encoding: String,
    /// Schema name (`sensor_msgs/msg/Image`), empty when the channel has no schema.
    pub schema_name: String,
    /// Schema encoding (`ros2msg`, `protobuf`, ...).
    pub schema_encoding: String,
}

/// Where a message's bytes live: in the memory map (uncompressed chunks, no copy) or in a
/// decompressed buffer. Dereferences to the serialised message.
#[derive(Clone, Default)]
pub struct MessageBytes {
    storage: Storage,
    start: usize,
    end: usize,
}

#[derive(Clone, Default)]
enum Storage {
    #[default]
    Empty,
    Mapped(Arc<Mmap>),
    Owned(Vec<u8>),
}

impl std::ops::Deref for MessageBytes {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        let all: &[u8] = match &self.storage {
            Storage::Empty => &[],
            Storage::Mapped(map) => map,
            Storage::Owned(buf) => buf,
        };
        all.get(self.start..self.end).unwrap_or_default()
    }
}

impl std::fmt::Debug for MessageBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MessageBytes({} bytes)", self.end.saturating_sub(self.start))
    }
}

/// One message read from the file.
#[derive(Debug, Clone)]
pub struct ScannedMessage {
    /// The channel it was published on.
    pub channel: Arc<ChannelInfo>,
    /// Log time, nanoseconds.
    pub log_time_ns: u64,
    /// The serialised message (empty when the scanner was told not to keep this topic's data).
    pub data: MessageBytes,
}

/// A record body: borrowed from the map at a byte offset, or decompressed.
enum Body<'a> {
    Mapped(&'a [u8], usize),
    Owned(Vec<u8>),
}

impl Body<'_> {
    fn bytes(&self) -> &[u8] {
        match self {
            Self::Mapped(b, _) => b,
            Self::Owned(v) => v,
        }
    }
}

/// Bytes of a message record before its data: channel id, sequence, log and publish times.
const MESSAGE_HEADER_LEN: usize = 2 + 4 + 8 + 8;

/// Which messages a scan yields and whose bytes it copies.
#[derive(Debug, Clone, Default)]
pub enum ScanFilter {
    /// Every message, with its data.
    #[default]
    All,
    /// Every message, but data only for these topics (the others come with empty data).
    HeadersExcept(HashSet<String>),
    /// Only messages of these topics.
    Topics(HashSet<String>),
}

impl ScanFilter {
    fn wants(&self, topic: &str) -> (bool, bool) {
        match self {
            Self::All => (true, true),
            Self::HeadersExcept(keep) => (true, keep.contains(topic)),
            Self::Topics(keep) => {
                let k = keep.contains(topic);
                (k, k)
            }
        }
    }
}

/// Bounds-checked little-endian reads over a record body.
struct Fields<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let out = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(out)
    }

    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }

    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }

    fn string(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        Some(String::from_utf8_lossy(self.take(n)?).into_owned())
    }

    fn rest(&mut self) -> &'a [u8] {
        let out = self.buf.get(self.pos..).unwrap_or_default();
        self.pos = self.buf.len();
        out
    }
}

/// Splits `buf` at `pos` into `(opcode, body, next_pos)`; `Err(true)` when the record is cut
/// short by the end of `buf`, `Err(false)` at the exact end.
fn split_record(buf: &[u8], pos: usize) -> std::result::Result<(u8, &[u8], usize), bool> {
    let rest = buf.get(pos..).unwrap_or_default();
    if rest.is_empty() {
        return Err(false);
    }
    let Some((&op, after_op)) = rest.split_first() else { return Err(false) };
    let Some((len_bytes, _)) = after_op.split_first_chunk::<8>() else { return Err(true) };
    let len = u64::from_le_bytes(*len_bytes);
    let start = pos + 9;
    let end = usize::try_from(len).ok().and_then(|l| start.checked_add(l)).filter(|&e| e <= buf.len());
    match end.and_then(|e| buf.get(start..e).map(|b| (b, e))) {
        Some((body, e)) => Ok((op, body, e)),
        None => Err(true),
    }
}

/// Where the scanner is inside the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Position {
    /// At a top-level record.
    TopLevel,
    /// Inside the records of an uncompressed chunk, `start..end` of the map, next record at `at`.
    InChunk { at: usize, end: usize, truncated: bool },
    /// Finished.
    Done,
}

/// Lazily yields the messages of one MCAP file (see the module docs).
pub struct McapScanner {
    path: PathBuf,
    map: Arc<Mmap>,
    pos: usize,
    position: Position,
    pending: VecDeque<ScannedMessage>,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    filter: ScanFilter,
    warnings: Vec<String>,
    messages_read: usize,
}

impl std::fmt::Debug for McapScanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapScanner").field("path", &self.path).field("pos", &self.pos).finish_non_exhaustive()
    }
}

impl McapScanner {
    /// Memory-maps `path` and checks the leading magic.
    pub fn open(path: &Path, filter: ScanFilter) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        // SAFETY: the map is read-only and private to this scanner; the bag is not expected to be
        // modified while it is read (a writer appending to it would only add bytes past those read).
        let map = unsafe { Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        if map.get(..8) != Some(MCAP_MAGIC.as_slice()) {
            return Err(Error::layout(path, "not an MCAP file (missing the \\x89MCAP0 magic at the start)"));
        }
        Ok(Self {
            path: path.to_path_buf(),
            map: Arc::new(map),
            pos: 8,
            position: Position::TopLevel,
            pending: VecDeque::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            filter,
            warnings: Vec::new(),
            messages_read: 0,
        })
    }

    /// The file being scanned.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Channels seen so far.
    pub fn channels(&self) -> impl Iterator<Item = &Arc<ChannelInfo>> {
        self.channels.values()
    }

    /// Channels declared in the file's summary section (empty when it has none or it is
    /// unreadable): topics that never got a message may be declared only there.
    pub fn summary_channels(&self) -> Vec<ChannelInfo> {
        let Ok(Some(summary)) = mcap::Summary::read(&self.map) else { return Vec::new() };
        let mut out: Vec<ChannelInfo> = summary
            .channels
            .values()
            .map(|c| {
                let (schema_name, schema_encoding) =
                    c.schema.as_ref().map(|s| (s.name.clone(), s.encoding.clone())).unwrap_or_default();
                ChannelInfo {
                    id: c.id,
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name,
                    schema_encoding,
                }
            })
            .collect();
        out.sort_by_key(|c| c.id);
        out
    }

    /// Non-fatal problems met so far (truncation).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    fn bag_error(&self, message: String) -> Error {
        Error::Bag { path: self.path.clone(), topic: String::new(), index: self.messages_read, message }
    }

    fn handle_record(&mut self, op: u8, record: Body<'_>, offset: usize) -> Result<()> {
        let body = record.bytes();
        match op {
            OP_SCHEMA => {
                let mut f = Fields::new(body);
                let parsed = (|| Some((f.u16()?, f.string()?, f.string()?)))();
                let (id, name, encoding) =
                    parsed.ok_or_else(|| self.bag_error(format!("malformed schema record at byte {offset}")))?;
                self.schemas.insert(id, (name, encoding));
            }
            OP_CHANNEL => {
                let mut f = Fields::new(body);
                let parsed = (|| Some((f.u16()?, f.u16()?, f.string()?, f.string()?)))();
                let (id, schema_id, topic, message_encoding) =
                    parsed.ok_or_else(|| self.bag_error(format!("malformed channel record at byte {offset}")))?;
                let (schema_name, schema_encoding) = self.schemas.get(&schema_id).cloned().unwrap_or_default();
                let info = ChannelInfo { id, topic, message_encoding, schema_name, schema_encoding };
                self.channels.insert(id, Arc::new(info));
            }
            OP_MESSAGE => {
                let mut f = Fields::new(body);
                let parsed = (|| Some((f.u16()?, f.u32()?, f.u64()?, f.u64()?)))();
                let (channel_id, _sequence, log_time_ns, _publish) =
                    parsed.ok_or_else(|| self.bag_error(format!("malformed message record at byte {offset}")))?;
                let channel = self.channels.get(&channel_id).cloned().ok_or_else(|| {
                    self.bag_error(format!("message at byte {offset} uses channel {channel_id}, never declared"))
                })?;
                self.messages_read += 1;
                let (yield_it, keep_data) = self.filter.wants(&channel.topic);
                if yield_it {
                    let len = body.len();
                    let data = match record {
                        _ if !keep_data => MessageBytes::default(),
                        Body::Mapped(_, start) => MessageBytes {
                            storage: Storage::Mapped(Arc::clone(&self.map)),
                            start: start + MESSAGE_HEADER_LEN,
                            end: start + len,
                        },
                        Body::Owned(buf) => {
                            MessageBytes { storage: Storage::Owned(buf), start: MESSAGE_HEADER_LEN, end: len }
                        }
                    };
                    self.pending.push_back(ScannedMessage { channel, log_time_ns, data });
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Parses a chunk header; returns (compression, uncompressed size, records bytes, records
    /// offset in the map, whether the records were cut short).
    fn chunk_parts(body: &[u8]) -> Option<(String, u64, &[u8], usize, bool)> {
        let mut f = Fields::new(body);
        let (_start, _end, uncompressed_size, _crc) = (f.u64()?, f.u64()?, f.u64()?, f.u32()?);
        let compression = f.string()?;
        let compressed_size = f.u64()?;
        let offset = f.pos;
        let rest = f.rest();
        let n = usize::try_from(compressed_size).unwrap_or(usize::MAX);
        let truncated = rest.len() < n;
        Some((compression, uncompressed_size, rest.get(..n.min(rest.len()))?, offset, truncated))
    }

    /// Decompresses one whole chunk record (`record` = opcode, length and body) into `pending`.
    fn decompress_chunk(&mut self, record: &[u8], uncompressed_size: u64, offset: usize) -> Result<()> {
        use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
        if uncompressed_size > MAX_CHUNK_BYTES {
            return Err(self.bag_error(format!(
                "chunk at byte {offset} claims {uncompressed_size} uncompressed bytes (limit {MAX_CHUNK_BYTES}): corrupt file?"
            )));
        }
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(uncompressed_size.max(record.len() as u64) as usize);
        let mut reader = LinearReader::new_with_options(options);
        let mut input = record;
        let mut records: Vec<(u8, Vec<u8>)> = Vec::new();
        while let Some(event) = reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let n = need.min(input.len());
                    let (head, tail) = input.split_at(n);
                    reader.insert(n).copy_from_slice(head);
                    reader.notify_read(n);
                    input = tail;
                }
                Ok(LinearReadEvent::Record { data, opcode }) => records.push((opcode, data.to_vec())),
                Err(e) => {
                    return Err(self.bag_error(format!("cannot decompress chunk at byte {offset}: {e}")));
                }
            }
        }
        for (op, body) in records {
            self.handle_record(op, Body::Owned(body), offset)?;
        }
        Ok(())
    }

    fn step(&mut self) -> Result<()> {
        match self.position {
            Position::Done => {}
            Position::InChunk { at, end, truncated } => {
                let map = Arc::clone(&self.map);
                let region = map.get(..end).unwrap_or_default();
                let outcome = split_record(region, at);
                let result = match outcome {
                    Ok((op, body, next)) => {
                        self.position = Position::InChunk { at: next, end, truncated };
                        self.handle_record(op, Body::Mapped(body, at + 9), at)
                    }
                    Err(cut) => {
                        if truncated || cut {
                            self.warnings.push(format!(
                                "{}: file ends inside a chunk at byte {} (recording cut short?): read the {} complete messages before the cut",
                                self.path.display(),
                                map.len(),
                                self.messages_read
                            ));
                            self.position = Position::Done;
                        } else {
                            self.position = Position::TopLevel;
                        }
                        Ok(())
                    }
                };
                result?;
            }
            Position::TopLevel => {
                let map = Arc::clone(&self.map);
                self.step_top_level(&map)?;
            }
        }
        Ok(())
    }

    fn step_top_level(&mut self, map: &[u8]) -> Result<()> {
        let at = self.pos;
        match split_record(map, at) {
            Err(cut) => {
                self.position = Position::Done;
                let what = if cut { "inside a record" } else { "without a data-end record or footer" };
                if cut && map.get(at) == Some(&OP_CHUNK) {
                    // A chunk cut short: salvage its complete records when it is uncompressed.
                    let body = map.get(at + 9..).unwrap_or_default();
                    match Self::chunk_parts(body) {
                        Some((compression, _, records, offset, _)) if compression.is_empty() => {
                            let start = at + 9 + offset;
                            self.position = Position::InChunk { at: start, end: start + records.len(), truncated: true };
                            return Ok(());
                        }
                        Some((compression, ..)) => self.warnings.push(format!(
                            "{}: file ends inside a {compression} chunk at byte {at} (recording cut short?): its messages are lost, read the {} complete messages before it",
                            self.path.display(),
                            self.messages_read
                        )),
                        None => self.warnings.push(format!(
                            "{}: file ends inside a chunk header at byte {at} (recording cut short?): read the {} complete messages before it",
                            self.path.display(),
                            self.messages_read
                        )),
                    }
                    return Ok(());
                }
                self.warnings.push(format!(
                    "{}: file ends {what} at byte {} (recording cut short?): read the {} complete messages before it",
                    self.path.display(),
                    map.len(),
                    self.messages_read
                ));
            }
            Ok((op, body, next)) => {
                self.pos = next;
                match op {
                    OP_CHUNK => {
                        let (compression, uncompressed_size, records, offset, _) = Self::chunk_parts(body)
                            .ok_or_else(|| self.bag_error(format!("malformed chunk header at byte {at}")))?;
                        if compression.is_empty() {
                            let start = at + 9 + offset;
                            self.position =
                                Position::InChunk { at: start, end: start + records.len(), truncated: false };
                        } else {
                            let record = map.get(at..next).unwrap_or_default();
                            self.decompress_chunk(record, uncompressed_size, at)?;
                        }
                    }
                    OP_DATA_END | OP_FOOTER => {
                        self.position = Position::Done;
                        if !map.ends_with(MCAP_MAGIC) {
                            self.warnings.push(format!(
                                "{}: the summary after byte {at} is incomplete (file not closed cleanly?): all {} messages were read",
                                self.path.display(),
                                self.messages_read
                            ));
                        }
                    }
                    _ => self.handle_record(op, Body::Mapped(body, at + 9), at)?,
                }
            }
        }
        Ok(())
    }
}

impl Iterator for McapScanner {
    type Item = Result<ScannedMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Some(Ok(m));
            }
            if self.position == Position::Done {
                return None;
            }
            if let Err(e) = self.step() {
                self.position = Position::Done;
                return Some(Err(e));
            }
        }
    }
}
