//! Reading a flight log back: channels, schemas, counts, time range, the run's metadata
//! and typed access to each topic.
//!
//! The reader never trusts the file. It walks the records from the start (MCAP's linear
//! reader), decompresses each chunk on its own and keeps whatever it could read: a file
//! whose recorder was killed (no summary, a cut-off last chunk), a damaged chunk in the
//! middle, unknown channels or a missing topic give a partial log and a warning in
//! [`FlightLog::warnings`], never a panic. Only a file that is not MCAP at all (or
//! cannot be read) is an error.
//!
//! Memory does not grow with the file: opening it walks it once and keeps only the
//! channels, schemas, metadata and per-channel counts; every message iterator
//! ([`FlightLog::messages`], [`FlightLog::raw_messages`]) walks the file again,
//! holding one decoded chunk at a time.

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::io::Read;
use std::marker::PhantomData;
use std::path::Path;
use std::sync::Arc;

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader as SansIoReader, LinearReaderOptions};
use updraft_interfaces::{Scenario, topics};

use crate::record::Recordable;
use crate::writer::{
    KEY_SCENARIO_TOML, KEY_VERSION, LossReport, METADATA_LOSSES, METADATA_RUN, SequenceTracker,
};

/// One channel of the file, with what was read of it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    /// Empty when the channel has no schema.
    pub schema_name: String,
    pub schema_encoding: String,
    /// The schema text (lossy UTF-8).
    pub schema: String,
    /// Messages read on this channel.
    pub message_count: u64,
    /// Smallest and largest `log_time` read, ns.
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
}

impl ChannelInfo {
    /// Mean message rate over the channel's own time span, Hz (None below 2 messages
    /// or for a zero span).
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_log_time_ns?, self.last_log_time_ns?);
        if self.message_count < 2 || b <= a {
            return None;
        }
        Some((self.message_count - 1) as f64 / ((b - a) as f64 * 1e-9))
    }
}

/// A message as stored: its channel, times and payload bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMessage {
    pub channel_id: u16,
    /// MCAP `sequence` (the low 32 bits of the header's `seq` for our files).
    pub sequence: u32,
    /// Sim time for our files, ns.
    pub log_time_ns: u64,
    /// Wall time for our files, ns.
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// Why a file could not be opened at all.
#[derive(Debug)]
pub enum LogError {
    /// The file could not be read.
    Io(String, std::io::Error),
    /// The bytes are not an MCAP file.
    NotMcap(String),
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "cannot read {p}: {e}"),
            Self::NotMcap(why) => write!(f, "not an MCAP file: {why}"),
        }
    }
}

impl std::error::Error for LogError {}

/// Why one message could not be decoded into its type.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeError {
    pub topic: String,
    pub log_time_ns: u64,
    pub reason: String,
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot decode a {} message at log time {} ns: {}",
            self.topic, self.log_time_ns, self.reason
        )
    }
}

impl std::error::Error for DecodeError {}

/// A decoded message with its record times.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub msg: T,
}

/// Every message of one topic that decoded, and what did not.
#[derive(Debug, Clone)]
pub struct TopicRead<T> {
    pub messages: Vec<T>,
    pub decode_errors: u64,
    /// The first decode error, for the user.
    pub first_error: Option<DecodeError>,
}

/// Where the file's bytes are: walked again by every message iterator. A file is
/// kept open, so the log reads the file it opened even if the path is removed or
/// replaced meanwhile.
#[derive(Debug, Clone)]
enum Source {
    Memory(Arc<[u8]>),
    File(Arc<std::fs::File>),
}

/// A reader of an open file from its start, by positional reads (every iterator has
/// its own position on the one shared handle).
struct FileFromStart {
    file: Arc<std::fs::File>,
    pos: u64,
}

impl Read for FileFromStart {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use std::os::unix::fs::FileExt;
        let n = self.file.read_at(buf, self.pos)?;
        self.pos += n as u64;
        Ok(n)
    }
}

impl Default for Source {
    fn default() -> Self {
        Self::Memory(Arc::from(Vec::new()))
    }
}

impl Source {
    fn reader(&self) -> std::io::Result<Box<dyn Read>> {
        Ok(match self {
            Self::Memory(b) => Box::new(std::io::Cursor::new(b.clone())),
            Self::File(f) => Box::new(std::io::BufReader::with_capacity(
                1 << 16,
                FileFromStart {
                    file: f.clone(),
                    pos: 0,
                },
            )),
        })
    }
}

/// A flight log: what the file holds (channels, counts, metadata), its messages read
/// from the file on demand.
#[derive(Debug, Clone, Default)]
pub struct FlightLog {
    channels: Vec<ChannelInfo>,
    source: Source,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    warnings: Vec<String>,
    complete: bool,
    file_size: usize,
}

/// Bytes of the footer record (opcode, length, body) and the end magic.
const FOOTER_AND_MAGIC: usize = 1 + 8 + 20 + 8;

impl FlightLog {
    /// Reads the file's structure (see the module docs: memory does not grow with the
    /// file). Errors only if it cannot be read, is not a regular file, or is not MCAP.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let io = |e| LogError::Io(path.display().to_string(), e);
        // Checked by path first (opening a FIFO would block), then on the handle.
        let regular = |m: &std::fs::Metadata| m.is_file();
        let mut f = match std::fs::metadata(path).map_err(io)? {
            m if regular(&m) => std::fs::File::open(path).map_err(io)?,
            _ => {
                return Err(LogError::NotMcap(format!(
                    "{} is not a regular file",
                    path.display()
                )));
            }
        };
        let meta = f.metadata().map_err(io)?;
        if !regular(&meta) {
            return Err(LogError::NotMcap(format!(
                "{} is not a regular file",
                path.display()
            )));
        }
        let size = usize::try_from(meta.len()).unwrap_or(usize::MAX);
        let mut head = Vec::with_capacity(mcap::MAGIC.len());
        (&mut f)
            .take(mcap::MAGIC.len() as u64)
            .read_to_end(&mut head)
            .map_err(io)?;
        // The footer is read from the end of the file, after the magic it needs.
        let mut tail = mcap::MAGIC.to_vec();
        if size >= 2 * mcap::MAGIC.len() + FOOTER_AND_MAGIC {
            use std::io::{Seek, SeekFrom};
            f.seek(SeekFrom::End(-(FOOTER_AND_MAGIC as i64)))
                .map_err(io)?;
            f.read_to_end(&mut tail).map_err(io)?;
        }
        Self::walk(
            &head,
            size,
            Source::File(Arc::new(f)),
            mcap::read::footer(&tail).is_ok(),
        )
    }

    /// Reads an MCAP file held in memory (see the module docs for what is tolerated).
    pub fn from_bytes(buf: &[u8]) -> Result<Self, LogError> {
        let footer = mcap::read::footer(buf).is_ok();
        Self::walk(buf, buf.len(), Source::Memory(Arc::from(buf)), footer)
    }

    fn walk(head: &[u8], size: usize, source: Source, footer: bool) -> Result<Self, LogError> {
        if head.len() < mcap::MAGIC.len() || &head[..mcap::MAGIC.len()] != mcap::MAGIC {
            return Err(LogError::NotMcap(if head.is_empty() {
                "the file is empty".to_string()
            } else {
                "it does not start with the MCAP magic bytes".to_string()
            }));
        }
        let mut log = FlightLog {
            file_size: size,
            source,
            ..Default::default()
        };
        let mut acc = Accumulator::default();
        let mut counts = Counts::default();
        let mut data_end = false;
        let mut cut_off = None;
        let mut bad_chunks = 0u64;
        let mut first_chunk_error = None;
        let mut walker =
            Walker::new(&log.source, size).map_err(|e| LogError::Io("the log".into(), e))?;
        while let Some(step) = walker.next_step() {
            match step {
                // A chunk is decoded on its own: a damaged one loses only itself; a
                // record that does not parse is skipped like a damaged chunk.
                Step::Staged(Ok(staged)) => acc.absorb(staged, &mut counts),
                Step::Staged(Err(e)) => {
                    first_chunk_error.get_or_insert(e);
                    bad_chunks += 1;
                }
                Step::DataEnd => data_end = true,
                Step::Cut(e) => cut_off = Some(e),
            }
        }
        if let Some(e) = &cut_off {
            log.warnings.push(format!(
                "the file is cut off or damaged ({e}); kept the {} messages read before \
                 that point (was the recorder killed?)",
                counts.total
            ));
        }
        let cut_off = cut_off.is_some();
        if bad_chunks > 0 {
            log.warnings.push(format!(
                "{bad_chunks} damaged chunk(s) or record(s) skipped (first: {})",
                first_chunk_error.unwrap_or_default()
            ));
        }
        // Complete = the data section ended properly and the footer and end magic exist.
        log.complete = data_end && footer;
        if !data_end && !cut_off {
            log.warnings.push(
                "the file ends without its summary (the recorder did not finish it: \
                 killed?); everything before the cut was read"
                    .to_string(),
            );
        } else if data_end && !log.complete {
            log.warnings.push(
                "the summary section at the end of the file is damaged; all data was read"
                    .to_string(),
            );
        }
        acc.finish(&mut log, counts);
        Ok(log)
    }

    /// Every message on one of `ids`, in file order, read from the file.
    fn stream(&self, ids: Vec<u16>) -> RawStream {
        let walker = Walker::new(&self.source, self.file_size);
        RawStream {
            open_error: walker.as_ref().err().map(|e| e.to_string()),
            walker: walker.ok(),
            pending: VecDeque::new(),
            ids,
        }
    }

    /// Channels in id order, with message counts and time ranges as read.
    pub fn channels(&self) -> &[ChannelInfo] {
        &self.channels
    }

    /// The first channel on `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }

    /// Messages read, all channels.
    pub fn message_count(&self) -> u64 {
        self.channels.iter().map(|c| c.message_count).sum()
    }

    /// Messages read on `topic` (all channels of that topic).
    pub fn topic_count(&self, topic: &str) -> u64 {
        self.channels
            .iter()
            .filter(|c| c.topic == topic)
            .map(|c| c.message_count)
            .sum()
    }

    /// Smallest and largest log time of any message, ns.
    pub fn time_range_ns(&self) -> Option<(u64, u64)> {
        let first = self
            .channels
            .iter()
            .filter_map(|c| c.first_log_time_ns)
            .min()?;
        let last = self
            .channels
            .iter()
            .filter_map(|c| c.last_log_time_ns)
            .max()?;
        Some((first, last))
    }

    /// Every metadata record, by name (a repeated name: the last one wins).
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    /// The scenario TOML recorded by the run (None if absent or empty).
    pub fn scenario_toml(&self) -> Option<&str> {
        self.metadata
            .get(METADATA_RUN)?
            .get(KEY_SCENARIO_TOML)
            .map(String::as_str)
            // An empty text would parse as the default scenario: it means "none given".
            .filter(|t| !t.trim().is_empty())
    }

    /// The recorded scenario, parsed and validated.
    pub fn scenario(&self) -> Result<Scenario, String> {
        let text = self
            .scenario_toml()
            .ok_or("the log holds no scenario (metadata record `updraft`)")?;
        Scenario::from_toml(text).map_err(|e| format!("the log's scenario is invalid: {e}"))
    }

    /// Software version that recorded the file.
    pub fn software_version(&self) -> Option<&str> {
        self.metadata
            .get(METADATA_RUN)?
            .get(KEY_VERSION)
            .map(String::as_str)
    }

    /// The recorder's loss counts (None if the recorder did not finish the file, or the
    /// record is damaged; the reason is in the error).
    pub fn losses(&self) -> Result<LossReport, String> {
        let m = self.metadata.get(METADATA_LOSSES).ok_or(
            "the log holds no loss counts (metadata record `updraft.losses`, written when \
             the recorder finishes the file)",
        )?;
        LossReport::from_metadata(m)
    }

    /// Loss counts recomputed from the header sequence numbers found in the file (per
    /// topic, and per component on `health`), the way the recorder counts them. For a
    /// file the recorder did not finish (no [`Self::losses`]), or a foreign one.
    /// `written` is what was read; messages without a readable header are `rejected`.
    pub fn sequence_report(&self) -> LossReport {
        #[derive(serde::Deserialize)]
        struct Probe {
            header: updraft_interfaces::Header,
            #[serde(default)]
            component: u32,
        }
        let mut trackers: BTreeMap<(String, u32), SequenceTracker> = BTreeMap::new();
        let mut report = LossReport::default();
        for c in &self.channels {
            report.per_topic.entry(c.topic.clone()).or_default();
        }
        let all = self.channels.iter().map(|c| c.id).collect();
        for m in self.stream(all) {
            let Some(c) = self.channel_by_id(m.channel_id) else {
                continue;
            };
            let entry = report.per_topic.entry(c.topic.clone()).or_default();
            match serde_json::from_slice::<Probe>(&m.data) {
                Ok(p) => {
                    entry.written += 1;
                    let key = if c.topic == topics::HEALTH {
                        p.component
                    } else {
                        0
                    };
                    trackers
                        .entry((c.topic.clone(), key))
                        .or_default()
                        .observe(p.header.seq);
                }
                Err(_) => {
                    entry.received += 1;
                    entry.rejected += 1;
                }
            }
        }
        for ((topic, _), t) in trackers {
            let c = t.counts();
            let e = report.per_topic.entry(topic).or_default();
            e.received += c.received;
            e.lost += c.lost;
            e.duplicates += c.duplicates;
            e.reordered += c.reordered;
            e.restarts += c.restarts;
        }
        report
    }

    /// Problems met while reading, for the user.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Whether the file was finished (data end, summary, footer and end magic).
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// File size, bytes.
    pub fn file_size(&self) -> usize {
        self.file_size
    }

    /// Whether the log holds plant truth (a simulated run; a real flight has none).
    pub fn has_truth(&self) -> bool {
        self.topic_count(topics::PLANT_TRUTH) > 0
    }

    /// Messages of `topic` in file order (read from the file as iterated).
    pub fn raw_messages(&self, topic: &str) -> impl Iterator<Item = RawMessage> + use<> {
        let ids: Vec<u16> = self
            .channels
            .iter()
            .filter(|c| c.topic == topic)
            .map(|c| c.id)
            .collect();
        self.stream(ids)
    }

    /// The channel of a raw message.
    pub fn channel_by_id(&self, id: u16) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.id == id)
    }

    /// Typed messages of `T`'s topic in file order, with their record times.
    pub fn messages<T: Recordable>(&self) -> Messages<'_, T> {
        let ids: Vec<(u16, bool)> = self
            .channels
            .iter()
            .filter(|c| c.topic == T::TOPIC)
            .map(|c| (c.id, c.message_encoding == "json"))
            .collect();
        Messages {
            stream: self.stream(ids.iter().map(|i| i.0).collect()),
            ids,
            _log: PhantomData,
            _t: PhantomData,
        }
    }

    /// The messages of `T`'s topic that decode, in header sim-time order (a foreign or
    /// reordered file may interleave them; the order of equal times is kept).
    pub fn read_sorted<T: Recordable>(&self) -> Vec<T> {
        let mut v = self.read_all::<T>().messages;
        v.sort_by_key(|m| m.header().sim_time_ns);
        v
    }

    /// At most `cap` messages of `T`'s topic that decode, spread evenly over the file
    /// (every k-th, k doubling whenever `cap` would be passed), in header sim-time
    /// order: what a figure needs, in memory bounded by `cap` however long the flight.
    pub fn read_decimated<T: Recordable>(&self, cap: usize) -> Vec<T> {
        let cap = cap.max(2);
        let mut kept = Vec::new();
        let mut stride = 1usize;
        for (i, m) in self.messages::<T>().filter_map(Result::ok).enumerate() {
            if i % stride != 0 {
                continue;
            }
            if kept.len() == cap {
                // Keep every other one (indices 0, 2·stride, …) and halve the rate.
                let mut k = 0;
                kept.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                stride *= 2;
                if i % stride != 0 {
                    continue;
                }
            }
            kept.push(m.msg);
        }
        kept.sort_by_key(|m| m.header().sim_time_ns);
        kept
    }

    /// How many messages of `T`'s topic do not decode (or are implausible), and the
    /// first error; the messages are not kept.
    pub fn read_errors<T: Recordable>(&self) -> (u64, Option<DecodeError>) {
        let mut n = 0;
        let mut first = None;
        for e in self.messages::<T>().filter_map(Result::err) {
            n += 1;
            first.get_or_insert(e);
        }
        (n, first)
    }

    /// All messages of `T`'s topic that decode; counts those that do not.
    pub fn read_all<T: Recordable>(&self) -> TopicRead<T> {
        let mut out = TopicRead {
            messages: Vec::new(),
            decode_errors: 0,
            first_error: None,
        };
        for m in self.messages::<T>() {
            match m {
                Ok(s) => out.messages.push(s.msg),
                Err(e) => {
                    out.decode_errors += 1;
                    out.first_error.get_or_insert(e);
                }
            }
        }
        out
    }
}

/// Iterator of [`FlightLog::messages`].
pub struct Messages<'a, T> {
    stream: RawStream,
    /// Channel ids of the topic, and whether each is JSON.
    ids: Vec<(u16, bool)>,
    _log: PhantomData<&'a FlightLog>,
    _t: PhantomData<T>,
}

impl<T: Recordable> Iterator for Messages<'_, T> {
    type Item = Result<Stamped<T>, DecodeError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(e) = self.stream.open_error.take() {
            return Some(Err(DecodeError {
                topic: T::TOPIC.to_string(),
                log_time_ns: 0,
                reason: format!("cannot read the file again: {e}"),
            }));
        }
        for m in self.stream.by_ref() {
            let Some(&(_, json)) = self.ids.iter().find(|(id, _)| *id == m.channel_id) else {
                continue;
            };
            let err = |reason: String| DecodeError {
                topic: T::TOPIC.to_string(),
                log_time_ns: m.log_time_ns,
                reason,
            };
            if !json {
                return Some(Err(
                    err("the channel's message encoding is not json".into()),
                ));
            }
            return Some(
                serde_json::from_slice::<T>(&m.data)
                    .map_err(|e| e.to_string())
                    .and_then(|msg| msg.check().map(|()| msg))
                    .map(|msg| Stamped {
                        log_time_ns: m.log_time_ns,
                        publish_time_ns: m.publish_time_ns,
                        msg,
                    })
                    .map_err(err),
            );
        }
        None
    }
}

/// Messages of some channels in file order, one decoded chunk held at a time.
struct RawStream {
    walker: Option<Walker>,
    /// Why the file could not be opened again (reported once by [`Messages`]).
    open_error: Option<String>,
    pending: VecDeque<RawMessage>,
    ids: Vec<u16>,
}

impl Iterator for RawStream {
    type Item = RawMessage;

    fn next(&mut self) -> Option<RawMessage> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Some(m);
            }
            let walker = self.walker.as_mut()?;
            match walker.next_step()? {
                Step::Staged(Ok(acc)) => {
                    let ids = &self.ids;
                    self.pending.extend(
                        acc.messages
                            .into_iter()
                            .filter(|m| ids.contains(&m.channel_id)),
                    );
                }
                Step::Staged(Err(_)) => {}
                Step::DataEnd | Step::Cut(_) => return None,
            }
        }
    }
}

/// One step of the top-level walk.
enum Step {
    /// The records of one chunk, or one record outside chunks (`Err`: damaged).
    Staged(Result<Accumulator, String>),
    /// The data section ended.
    DataEnd,
    /// The file is cut off or damaged here; the walk is over.
    Cut(String),
}

/// The top-level walk over a file: records whole, chunks decoded one at a time; every
/// record length is bounded by the file's size.
struct Walker {
    input: Box<dyn Read>,
    reader: SansIoReader,
    over: bool,
}

impl Walker {
    fn new(source: &Source, size: usize) -> std::io::Result<Self> {
        let opts = LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_emit_chunks(true)
            .with_record_length_limit(size);
        Ok(Self {
            input: source.reader()?,
            reader: SansIoReader::new_with_options(opts),
            over: false,
        })
    }

    fn next_step(&mut self) -> Option<Step> {
        while !self.over {
            let ev = match self.reader.next_event() {
                None => {
                    self.over = true;
                    return None;
                }
                Some(Err(e)) => {
                    self.over = true;
                    return Some(Step::Cut(e.to_string()));
                }
                Some(Ok(ev)) => ev,
            };
            match ev {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    let read = loop {
                        match self.input.read(buf) {
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                            r => break r,
                        }
                    };
                    match read {
                        Ok(n) => self.reader.notify_read(n),
                        Err(e) => {
                            self.over = true;
                            return Some(Step::Cut(e.to_string()));
                        }
                    }
                }
                LinearReadEvent::Record { data, opcode } => {
                    if opcode == op::CHUNK {
                        return Some(Step::Staged(read_chunk(data)));
                    }
                    if opcode == op::DATA_END {
                        self.over = true;
                        return Some(Step::DataEnd);
                    }
                    let mut acc = Accumulator::default();
                    return Some(Step::Staged(
                        parse_record(opcode, data)
                            .map(|r| acc.take(r))
                            .map(|()| acc)
                            .map_err(|e| e.to_string()),
                    ));
                }
            }
        }
        None
    }
}

/// Messages counted per channel by the first walk.
#[derive(Default)]
struct Counts {
    total: u64,
    /// Count, first and last log time per channel id.
    per_channel: BTreeMap<u16, (u64, u64, u64)>,
}

/// Feeds `buf` to a sans-io MCAP reader and calls `f(opcode, body)` per record until
/// `f` returns false or the data ends; an error means the data is cut off or damaged.
fn for_each_record(
    buf: &[u8],
    opts: LinearReaderOptions,
    mut f: impl FnMut(u8, &[u8]) -> bool,
) -> Result<(), mcap::McapError> {
    let mut r = SansIoReader::new_with_options(opts);
    let mut rest = buf;
    while let Some(ev) = r.next_event() {
        match ev? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                r.insert(n).copy_from_slice(&rest[..n]);
                r.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                if !f(opcode, data) {
                    break;
                }
            }
        }
    }
    Ok(())
}

/// Decodes one chunk record body into its records. Its declared sizes are checked first
/// (the decompressor allocates them), every inner record is bounded by the declared
/// uncompressed size, and the CRC is checked.
fn read_chunk(body: &[u8]) -> Result<Accumulator, String> {
    let header = match parse_record(op::CHUNK, body)? {
        Record::Chunk { header, .. } => header,
        _ => return Err("not a chunk".into()),
    };
    plausible_chunk(&header)?;
    // The chunk alone, as a record stream: opcode, length, body.
    let mut one = Vec::with_capacity(body.len() + 9);
    one.push(op::CHUNK);
    one.extend_from_slice(&(body.len() as u64).to_le_bytes());
    one.extend_from_slice(body);
    let limit = usize::try_from(header.uncompressed_size)
        .unwrap_or(usize::MAX)
        .max(body.len());
    let opts = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(limit);
    let mut staged = Accumulator::default();
    let mut bad = None;
    for_each_record(&one, opts, |opcode, inner| {
        match parse_record(opcode, inner) {
            Ok(r) => {
                staged.take(r);
                true
            }
            Err(e) => {
                bad = Some(e);
                false
            }
        }
    })
    .map_err(|e| e.to_string())?;
    match bad {
        Some(e) => Err(e),
        None => Ok(staged),
    }
}

/// `mcap::parse_record` after [`lengths_fit`]: the parser reserves each string, byte
/// field and map at its declared length before reading it, so a lying length in a small
/// record would ask for up to 4 GiB (and abort the process); such a record is an error.
fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    lengths_fit(opcode, body)?;
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// Checks that every length-prefixed field of an MCAP record (strings, byte fields,
/// maps and arrays, per the MCAP specification's record layouts) lies within the
/// record's body. Fixed fields missing at the end are left to the parser.
fn lengths_fit(opcode: u8, body: &[u8]) -> Result<(), String> {
    /// Field kinds, in record order.
    #[derive(Clone, Copy)]
    enum F {
        /// A fixed field of this many bytes.
        Fixed(usize),
        /// u32 byte length, then that many bytes (a string, a byte array, a map of
        /// fixed-size entries).
        Len32,
        /// u64 byte length, then that many bytes.
        Len64,
        /// u32 byte length, then key and value strings (each a `Len32`) read until
        /// that many bytes are consumed.
        StrMap,
    }
    use F::*;
    let fields: &[F] = match opcode {
        op::HEADER => &[Len32, Len32],
        op::SCHEMA => &[Fixed(2), Len32, Len32, Len32],
        op::CHANNEL => &[Fixed(4), Len32, Len32, StrMap],
        op::CHUNK => &[Fixed(28), Len32, Len64],
        op::MESSAGE_INDEX => &[Fixed(2), Len32],
        op::CHUNK_INDEX => &[Fixed(32), Len32, Fixed(8), Len32],
        op::ATTACHMENT => &[Fixed(16), Len32, Len32, Len64],
        op::ATTACHMENT_INDEX => &[Fixed(40), Len32, Len32],
        op::STATISTICS => &[Fixed(38), Len32],
        op::METADATA => &[Len32, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Len32],
        _ => &[],
    };
    let name = |opcode: u8| format!("record 0x{opcode:02x}");
    let mut rest = body;
    let take = |n: u64, rest: &mut &[u8]| -> Result<(), String> {
        match usize::try_from(n).ok().filter(|n| *n <= rest.len()) {
            Some(n) => {
                *rest = &rest[n..];
                Ok(())
            }
            None => Err(format!(
                "{} declares a field of {n} bytes with {} left in its {}-byte body (damaged)",
                name(opcode),
                rest.len(),
                body.len()
            )),
        }
    };
    fn len32(rest: &[u8]) -> Option<u64> {
        rest.get(..4)
            .map(|b| u64::from(u32::from_le_bytes(b.try_into().expect("4 bytes"))))
    }
    for f in fields {
        match *f {
            Fixed(n) => {
                if rest.len() < n {
                    return Ok(());
                }
                rest = &rest[n..];
            }
            Len32 => {
                let Some(n) = len32(rest) else { return Ok(()) };
                rest = &rest[4..];
                take(n, &mut rest)?;
            }
            StrMap => {
                let Some(n) = len32(rest) else { return Ok(()) };
                rest = &rest[4..];
                // As mcap parses it: a key and a value string in turn until `n` bytes
                // are consumed, each bounded by the record's body, not by `n`.
                let start = rest.len();
                while ((start - rest.len()) as u64) < n {
                    for _ in 0..2 {
                        let Some(k) = len32(rest) else { return Ok(()) };
                        rest = &rest[4..];
                        take(k, &mut rest)?;
                    }
                }
            }
            Len64 => {
                let Some(b) = rest.get(..8) else {
                    return Ok(());
                };
                let n = u64::from_le_bytes(b.try_into().expect("8 bytes"));
                rest = &rest[8..];
                take(n, &mut rest)?;
            }
        }
    }
    Ok(())
}

/// Largest uncompressed chunk accepted, bytes.
const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Largest compression ratio accepted beyond the first 64 MiB (zstd on JSON reaches
/// 10–50; 1024 leaves room for foreign files of very repetitive data).
const MAX_CHUNK_RATIO: u64 = 1024;

fn plausible_chunk(h: &mcap::records::ChunkHeader) -> Result<(), String> {
    let u = h.uncompressed_size;
    let limit =
        MAX_CHUNK_BYTES.min((64 << 20).max(h.compressed_size.saturating_mul(MAX_CHUNK_RATIO)));
    if u > limit {
        return Err(format!(
            "a chunk declares {u} uncompressed bytes for {} compressed (damaged header)",
            h.compressed_size
        ));
    }
    if h.compression.is_empty() && u != h.compressed_size {
        return Err("an uncompressed chunk whose two sizes differ (damaged header)".into());
    }
    Ok(())
}

#[derive(Debug, Clone)]
struct SchemaRec {
    name: String,
    encoding: String,
    data: String,
}

#[derive(Debug, Clone)]
struct ChannelRec {
    topic: String,
    schema_id: u16,
    message_encoding: String,
}

/// Records gathered while reading (per chunk first, so a damaged chunk adds nothing).
#[derive(Default)]
struct Accumulator {
    schemas: BTreeMap<u16, SchemaRec>,
    channels: BTreeMap<u16, ChannelRec>,
    messages: Vec<RawMessage>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
}

impl Accumulator {
    fn take(&mut self, r: Record<'_>) {
        match r {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert(SchemaRec {
                    name: header.name,
                    encoding: header.encoding,
                    data: String::from_utf8_lossy(&data).into_owned(),
                });
            }
            Record::Channel(c) => {
                self.channels.entry(c.id).or_insert(ChannelRec {
                    topic: c.topic,
                    schema_id: c.schema_id,
                    message_encoding: c.message_encoding,
                });
            }
            Record::Message { header, data } => self.messages.push(RawMessage {
                channel_id: header.channel_id,
                sequence: header.sequence,
                log_time_ns: header.log_time,
                publish_time_ns: header.publish_time,
                data: data.into_owned(),
            }),
            Record::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            _ => {}
        }
    }

    /// Keeps `o`'s schemas, channels and metadata; counts its messages.
    fn absorb(&mut self, o: Accumulator, counts: &mut Counts) {
        for (k, v) in o.schemas {
            self.schemas.entry(k).or_insert(v);
        }
        for (k, v) in o.channels {
            self.channels.entry(k).or_insert(v);
        }
        for m in o.messages {
            counts.total += 1;
            let t = m.log_time_ns;
            let e = counts.per_channel.entry(m.channel_id).or_insert((0, t, t));
            *e = (e.0 + 1, e.1.min(t), e.2.max(t));
        }
        self.metadata.extend(o.metadata);
    }

    fn finish(self, log: &mut FlightLog, counts: Counts) {
        let mut infos: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
        for (id, c) in &self.channels {
            let schema = self.schemas.get(&c.schema_id);
            if c.schema_id != 0 && schema.is_none() {
                log.warnings.push(format!(
                    "channel {id} ({}) names schema {} which the file does not hold",
                    c.topic, c.schema_id
                ));
            }
            infos.insert(
                *id,
                ChannelInfo {
                    id: *id,
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
                    schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
                    schema: schema.map(|s| s.data.clone()).unwrap_or_default(),
                    message_count: 0,
                    first_log_time_ns: None,
                    last_log_time_ns: None,
                },
            );
        }
        let mut orphans = 0u64;
        for (id, (n, first, last)) in counts.per_channel {
            let Some(c) = infos.get_mut(&id) else {
                orphans += n;
                continue;
            };
            c.message_count = n;
            c.first_log_time_ns = Some(first);
            c.last_log_time_ns = Some(last);
        }
        if orphans > 0 {
            log.warnings.push(format!(
                "{orphans} message(s) on channels the file never defines were skipped"
            ));
        }
        for (name, m) in self.metadata {
            log.metadata.insert(name, m);
        }
        log.channels = infos.into_values().collect();
    }
}
