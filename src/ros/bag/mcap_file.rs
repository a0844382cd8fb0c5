//! One MCAP file of a bag: its channels and counts, and its messages in log-time order.
//!
//! A file with a footer, a summary and chunk indexes is read through its index
//! ([`IndexedReader`]: one chunk in memory at a time, log-time order across chunks). Any other
//! file (no summary, unchunked, or truncated) is walked record by record in file order
//! ([`walk`]); the walk also finds where a truncated file was cut.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::read::ChunkReader;
use mcap::records::{op, MessageHeader, Record};
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, SummaryReadEvent, SummaryReader,
};
use mcap::Summary;

use super::error::BagError;
use super::metadata;
use super::{Topic, Truncation};

/// The 8 bytes an MCAP file starts and ends with.
pub(super) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Footer record (opcode, length, 20-byte body) and the closing magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 20 + 8;

/// An opened MCAP file.
pub(super) struct McapFile {
    /// The file.
    pub path: PathBuf,
    /// Its channels by id, each with this file's message count.
    pub channels: BTreeMap<u16, Topic>,
    /// `custom_data` of the rosbag2 metadata record, for a lone file.
    pub custom_data: BTreeMap<String, String>,
    /// Where the file was cut, when its prefix is kept.
    pub truncation: Option<Truncation>,
    /// The summary, when the file is read through its index.
    summary: Option<Summary>,
}

/// A message as the file stores it, its channel still an id.
pub(super) struct RawMessage {
    pub header: MessageHeader,
    pub data: Vec<u8>,
}

impl McapFile {
    /// Opens `path`; a truncated file is an error unless `keep_prefix`.
    pub fn open(path: &Path, keep_prefix: bool) -> Result<Self, BagError> {
        let mut file = File::open(path).map_err(|e| BagError::io("open", path, e))?;
        let len = file
            .metadata()
            .map_err(|e| BagError::io("read", path, e))?
            .len();
        check_start_magic(&mut file, path, len)?;
        if has_footer(&mut file, path, len)? {
            if let Some(summary) = read_summary(&mut file, path, len)? {
                if is_indexed(&summary) {
                    return Self::indexed(file, path, summary);
                }
            }
        }
        Self::scanned(path, len, keep_prefix)
    }

    /// A file read through its summary.
    fn indexed(mut file: File, path: &Path, summary: Summary) -> Result<Self, BagError> {
        let counts = summary
            .stats
            .as_ref()
            .map(|s| s.channel_message_counts.clone())
            .unwrap_or_default();
        let mut channels = BTreeMap::new();
        for (id, channel) in &summary.channels {
            let type_name = channel.schema.as_ref().map_or("", |s| s.name.as_str());
            let mut topic = topic_of(
                &channel.topic,
                type_name,
                &channel.message_encoding,
                &channel.metadata,
            );
            topic.message_count = counts.get(id).copied().unwrap_or(0);
            channels.insert(*id, topic);
        }
        let mut custom_data = BTreeMap::new();
        for index in summary
            .metadata_indexes
            .iter()
            .filter(|i| i.name == "rosbag2")
        {
            let body = read_at(&mut file, path, index.offset, index.length as usize)?;
            if let Some(Record::Metadata(m)) = body
                .get(9..)
                .and_then(|b| mcap::parse_record(op::METADATA, b).ok())
            {
                custom_data = custom_data_of(&m.metadata, path);
            }
        }
        Ok(McapFile {
            path: path.to_owned(),
            channels,
            custom_data,
            truncation: None,
            summary: Some(summary),
        })
    }

    /// A file without a usable index: walked once for its channels and counts.
    fn scanned(path: &Path, len: u64, keep_prefix: bool) -> Result<Self, BagError> {
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        let mut channels: BTreeMap<u16, Topic> = BTreeMap::new();
        let mut custom_data = BTreeMap::new();
        let truncation = walk(path, len, |record| {
            match record {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name.clone());
                }
                Record::Channel(c) => {
                    let type_name = schemas.get(&c.schema_id).map_or("", String::as_str);
                    let topic = topic_of(&c.topic, type_name, &c.message_encoding, &c.metadata);
                    channels.entry(c.id).or_insert(topic);
                }
                Record::Message { header, .. } => {
                    if let Some(topic) = channels.get_mut(&header.channel_id) {
                        topic.message_count += 1;
                    }
                }
                Record::Metadata(m) if m.name == "rosbag2" => {
                    custom_data = custom_data_of(&m.metadata, path);
                }
                _ => {}
            }
            Ok(())
        })?;
        if let (Some(t), false) = (&truncation, keep_prefix) {
            return Err(t.clone().into());
        }
        Ok(McapFile {
            path: path.to_owned(),
            channels,
            custom_data,
            truncation,
            summary: None,
        })
    }

    /// The messages of channels `wanted`, in log-time order (ties in file order).
    pub fn messages(&self, wanted: &BTreeSet<u16>) -> Result<FileMessages, BagError> {
        if wanted.is_empty() {
            return Ok(FileMessages::Sorted(Vec::new().into_iter()));
        }
        let Some(summary) = &self.summary else {
            return self.sorted_messages(wanted);
        };
        let topics: Vec<&str> = wanted
            .iter()
            .filter_map(|id| self.channels.get(id).map(|t| t.name.as_str()))
            .collect();
        let options = IndexedReaderOptions::new().include_topics(topics);
        let reader = IndexedReader::new_with_options(summary, options)
            .map_err(|e| BagError::corrupt(&self.path, 0, e))?;
        let file = File::open(&self.path).map_err(|e| BagError::io("open", &self.path, e))?;
        Ok(FileMessages::Indexed(Box::new(Indexed {
            path: self.path.clone(),
            file,
            reader,
            wanted: wanted.clone(),
            buf: Vec::new(),
            chunk_offset: 0,
        })))
    }

    /// Walks the file again, keeping the messages of `wanted`, and sorts them by log time.
    fn sorted_messages(&self, wanted: &BTreeSet<u16>) -> Result<FileMessages, BagError> {
        let len = std::fs::metadata(&self.path)
            .map_err(|e| BagError::io("read", &self.path, e))?
            .len();
        let mut out = Vec::new();
        walk(&self.path, len, |record| {
            if let Record::Message { header, data } = record {
                if wanted.contains(&header.channel_id) {
                    out.push(RawMessage {
                        header: *header,
                        data: data.to_vec(),
                    });
                }
            }
            Ok(())
        })?;
        out.sort_by_key(|m| m.header.log_time);
        Ok(FileMessages::Sorted(out.into_iter()))
    }
}

/// A file's messages in log-time order.
pub(super) enum FileMessages {
    /// Through the index, a chunk at a time.
    Indexed(Box<Indexed>),
    /// Walked and sorted.
    Sorted(std::vec::IntoIter<RawMessage>),
}

/// The state of reading a file through its index.
pub(super) struct Indexed {
    path: PathBuf,
    file: File,
    reader: IndexedReader,
    wanted: BTreeSet<u16>,
    buf: Vec<u8>,
    /// The last chunk asked for, for error messages.
    chunk_offset: u64,
}

impl Iterator for FileMessages {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self {
            FileMessages::Sorted(it) => it.next().map(Ok),
            FileMessages::Indexed(ix) => ix.next_message().transpose(),
        }
    }
}

impl Indexed {
    fn next_message(&mut self) -> Result<Option<RawMessage>, BagError> {
        loop {
            let event = match self.reader.next_event() {
                None => return Ok(None),
                Some(e) => e.map_err(|e| BagError::corrupt(&self.path, self.chunk_offset, e))?,
            };
            match event {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    self.chunk_offset = offset;
                    self.buf.resize(length, 0);
                    let read = self
                        .file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| self.file.read_exact(&mut self.buf));
                    read.map_err(|e| chunk_read_error(&self.path, offset, e))?;
                    self.reader
                        .insert_chunk_record_data(offset, &self.buf)
                        .map_err(|e| BagError::corrupt(&self.path, offset, e))?;
                }
                IndexedReadEvent::Message { header, data } => {
                    // A file without message indexes yields every channel of a chunk.
                    if self.wanted.contains(&header.channel_id) {
                        return Ok(Some(RawMessage {
                            header,
                            data: data.to_vec(),
                        }));
                    }
                }
            }
        }
    }
}

fn chunk_read_error(path: &Path, offset: u64, e: io::Error) -> BagError {
    if e.kind() == io::ErrorKind::UnexpectedEof {
        BagError::corrupt(
            path,
            offset,
            "a chunk index points past the end of the file",
        )
    } else {
        BagError::io("read", path, e)
    }
}

/// A topic from a channel record and its schema's name.
fn topic_of(
    name: &str,
    type_name: &str,
    encoding: &str,
    metadata: &BTreeMap<String, String>,
) -> Topic {
    let meta = |key: &str| metadata.get(key).cloned().unwrap_or_default();
    Topic {
        name: name.to_owned(),
        type_name: type_name.to_owned(),
        serialization_format: encoding.to_owned(),
        type_hash: meta("topic_type_hash"),
        offered_qos_profiles: meta("offered_qos_profiles"),
        message_count: 0,
    }
}

/// `custom_data` of a rosbag2 metadata record's `serialized_metadata`, if it parses.
fn custom_data_of(record: &BTreeMap<String, String>, path: &Path) -> BTreeMap<String, String> {
    record
        .get("serialized_metadata")
        .and_then(|text| metadata::parse_info(text, path).ok())
        .map(|m| m.custom_data)
        .unwrap_or_default()
}

/// Whether the summary indexes every message: statistics, and chunk indexes if any message.
fn is_indexed(summary: &Summary) -> bool {
    summary
        .stats
        .as_ref()
        .is_some_and(|s| s.message_count == 0 || !summary.chunk_indexes.is_empty())
}

fn check_start_magic(file: &mut File, path: &Path, len: u64) -> Result<(), BagError> {
    let mut head = [0u8; 8];
    let n = (len as usize).min(8);
    file.read_exact(&mut head[..n])
        .map_err(|e| BagError::io("read", path, e))?;
    if head[..n] != MAGIC[..n] {
        return Err(BagError::NotABag {
            path: path.to_owned(),
            reason: "no MCAP magic at the start of the file".into(),
        });
    }
    if n < 8 {
        return Err(BagError::Truncated {
            path: path.to_owned(),
            offset: 0,
            len,
            what: "the file header",
        });
    }
    Ok(())
}

/// Whether the file ends with a footer record and the closing magic.
fn has_footer(file: &mut File, path: &Path, len: u64) -> Result<bool, BagError> {
    if len < MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return Ok(false);
    }
    let tail = read_at(
        file,
        path,
        len - FOOTER_AND_MAGIC,
        FOOTER_AND_MAGIC as usize,
    )?;
    Ok(tail[0] == op::FOOTER && tail[1..9] == 20u64.to_le_bytes() && tail[29..] == MAGIC[..])
}

fn read_summary(file: &mut File, path: &Path, len: u64) -> Result<Option<Summary>, BagError> {
    let corrupt = |e: mcap::McapError| BagError::corrupt(path, 0, format!("its summary: {e}"));
    let options = mcap::sans_io::SummaryReaderOptions::default().with_file_size(len);
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event.map_err(corrupt)? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file
                    .read(reader.insert(need))
                    .map_err(|e| BagError::io("read", path, e))?;
                if n == 0 {
                    return Err(corrupt(mcap::McapError::UnexpectedEof));
                }
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| BagError::io("read", path, e))?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

fn read_at(file: &mut File, path: &Path, offset: u64, len: usize) -> Result<Vec<u8>, BagError> {
    let mut buf = vec![0; len];
    file.seek(SeekFrom::Start(offset))
        .and_then(|_| file.read_exact(&mut buf))
        .map_err(|e| BagError::io("read", path, e))?;
    Ok(buf)
}

/// The name of what a record with `opcode` is, for [`Truncation::what`].
fn record_name(opcode: u8) -> &'static str {
    match opcode {
        op::CHUNK => "a chunk record",
        op::MESSAGE => "a message record",
        op::SCHEMA => "a schema record",
        op::CHANNEL => "a channel record",
        op::FOOTER => "the footer",
        op::DATA_END => "the data end record",
        op::MESSAGE_INDEX => "a message index record",
        _ if (op::CHUNK_INDEX..=op::SUMMARY_OFFSET).contains(&opcode) => "the summary section",
        _ => "a record",
    }
}

/// Visits every complete schema, channel, message and metadata record of the MCAP file at
/// `path` in file order, chunks opened, and returns where the file is cut, if it is (`None`
/// when it ends with its footer and closing magic). A chunk is visited only once it is
/// complete, so a cut chunk contributes nothing.
pub(super) fn walk(
    path: &Path,
    len: u64,
    mut visit: impl FnMut(&Record<'_>) -> Result<(), BagError>,
) -> Result<Option<Truncation>, BagError> {
    let file = File::open(path).map_err(|e| BagError::io("open", path, e))?;
    let mut input = BufReader::with_capacity(1 << 20, file);
    let cut = |offset: u64, what: &'static str| {
        Ok(Some(Truncation {
            path: path.to_owned(),
            offset,
            len,
            what,
        }))
    };
    let mut pos = MAGIC.len() as u64;
    input
        .seek(SeekFrom::Start(pos))
        .map_err(|e| BagError::io("read", path, e))?;
    let mut body = Vec::new();
    loop {
        if len - pos < 9 {
            return cut(
                pos,
                if pos == len {
                    "the footer"
                } else {
                    "a record header"
                },
            );
        }
        let mut head = [0u8; 9];
        input
            .read_exact(&mut head)
            .map_err(|e| BagError::io("read", path, e))?;
        let opcode = head[0];
        let body_len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        if body_len > len - pos - 9 {
            return cut(pos, record_name(opcode));
        }
        body.resize(body_len as usize, 0);
        input
            .read_exact(&mut body)
            .map_err(|e| BagError::io("read", path, e))?;
        let record_pos = pos;
        pos += 9 + body_len;
        if opcode == op::FOOTER {
            return if len - pos < MAGIC.len() as u64 {
                cut(pos, "the closing magic")
            } else {
                Ok(None)
            };
        }
        visit_record(path, record_pos, opcode, &body, &mut visit)?;
    }
}

/// Parses one top-level record and visits it, or the records of a chunk.
fn visit_record(
    path: &Path,
    pos: u64,
    opcode: u8,
    body: &[u8],
    visit: &mut impl FnMut(&Record<'_>) -> Result<(), BagError>,
) -> Result<(), BagError> {
    let wanted = [
        op::SCHEMA,
        op::CHANNEL,
        op::MESSAGE,
        op::METADATA,
        op::CHUNK,
    ];
    if !wanted.contains(&opcode) {
        return Ok(());
    }
    let corrupt = |e: mcap::McapError| BagError::corrupt(path, pos, e);
    match mcap::parse_record(opcode, body).map_err(corrupt)? {
        Record::Chunk { header, data } => {
            for record in ChunkReader::new(header, &data).map_err(corrupt)? {
                visit(&record.map_err(corrupt)?)?;
            }
            Ok(())
        }
        record => visit(&record),
    }
}
