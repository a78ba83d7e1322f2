//! The MCAP plumbing shared by datasets and episode recordings: atomic
//! writing through a temporary file, validated opening, metadata records and
//! a streaming message cursor over the chunk index.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, ErrorKind, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::{Compression, Summary, WriteOptions};

use crate::error::{Error, Result};
use crate::tensor::{self, Dtype, Element};

/// Message encoding of tensor channels.
pub const TENSOR_MESSAGE_ENCODING: &str = "l2m.tensor";
/// Schema encoding of tensor channels (the schema data is a JSON descriptor).
pub const TENSOR_SCHEMA_ENCODING: &str = "l2m.tensor.descriptor+json";

/// The temporary path a writer for `path` writes to before the final rename:
/// the same directory, the file name with `.tmp` appended.
pub fn temp_path(path: &Path) -> PathBuf {
    with_suffix(path, ".tmp")
}

/// `path` with `suffix` appended to its file name (`a.mcap` -> `a.mcap.tmp`).
pub(crate) fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(suffix);
    path.with_file_name(name)
}

/// An MCAP file being written to its temporary path; [`finish`](Self::finish)
/// renames it into place. Dropped unfinished, it leaves an incomplete file
/// (no summary, no footer) at the temporary path only.
pub(crate) struct AtomicMcap {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    buf: Vec<u8>,
}

impl AtomicMcap {
    pub fn create(path: &Path, profile: &str) -> Result<Self> {
        if path.file_name().is_none() {
            return Err(Error::invalid(
                "output path",
                format!("`{}` has no file name", path.display()),
            ));
        }
        let tmp = temp_path(path);
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, "creating", e))?;
        // Single-threaded zstd keeps the output byte-for-byte deterministic.
        let options = WriteOptions::new()
            .profile(profile)
            .compression(Some(Compression::Zstd))
            .compression_threads(0);
        let writer = options
            .create(BufWriter::new(file))
            .map_err(|e| Error::mcap(&tmp, "writing the header", e))?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            writer: Some(writer),
            buf: Vec::new(),
        })
    }

    /// The temporary path being written.
    pub fn temp(&self) -> &Path {
        &self.tmp
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn writer(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.writer.as_mut().expect("writer present until finish")
    }

    pub fn add_tensor_channel(
        &mut self,
        topic: &str,
        dtype: Dtype,
        axes: &[&str],
        description: &str,
    ) -> Result<u16> {
        let schema = tensor::schema_descriptor(dtype, axes, description);
        let name = format!(
            "l2m.tensor.{}",
            topic.trim_start_matches('/').replace('/', ".")
        );
        let tmp = self.tmp.clone();
        let w = self.writer();
        let schema_id = w
            .add_schema(&name, TENSOR_SCHEMA_ENCODING, &schema)
            .map_err(|e| Error::mcap(&tmp, format!("adding the schema of {topic}"), e))?;
        w.add_channel(schema_id, topic, TENSOR_MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(|e| Error::mcap(&tmp, format!("adding channel {topic}"), e))
    }

    pub fn add_json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        json_schema: &serde_json::Value,
    ) -> Result<u16> {
        let schema = serde_json::to_vec_pretty(json_schema).expect("static JSON schema");
        let tmp = self.tmp.clone();
        let w = self.writer();
        let schema_id = w
            .add_schema(schema_name, "jsonschema", &schema)
            .map_err(|e| Error::mcap(&tmp, format!("adding the schema of {topic}"), e))?;
        w.add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|e| Error::mcap(&tmp, format!("adding channel {topic}"), e))
    }

    /// A channel of a Foxglove schema (`foxglove.RawImage`, ...): the
    /// schema's protobuf descriptor from the Foxglove SDK, message encoding
    /// `protobuf`, so viewers and readers that know the Foxglove schemas
    /// (Foxglove, `rerun mcap convert`, the Python protobuf decoder) read it.
    pub fn add_foxglove_channel<M: foxglove::Encode>(&mut self, topic: &str) -> Result<u16> {
        self.add_foxglove_channel_with::<M>(topic, BTreeMap::new())
    }

    /// [`Self::add_foxglove_channel`] with channel metadata.
    pub fn add_foxglove_channel_with<M: foxglove::Encode>(
        &mut self,
        topic: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<u16> {
        let schema = M::get_schema().expect("the Foxglove message types have schemas");
        let tmp = self.tmp.clone();
        let w = self.writer();
        let schema_id = w
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .map_err(|e| Error::mcap(&tmp, format!("adding the schema of {topic}"), e))?;
        w.add_channel(schema_id, topic, &M::get_message_encoding(), &metadata)
            .map_err(|e| Error::mcap(&tmp, format!("adding channel {topic}"), e))
    }

    /// A channel of a ROS 2 message type (`sensor_msgs/msg/Image`, ...):
    /// schema encoding `ros2msg` with the message definition `msgdef` (the
    /// type's `.msg` text and its dependencies, as rosbag2 stores it),
    /// message encoding `cdr`.
    pub fn add_ros2_channel(&mut self, topic: &str, datatype: &str, msgdef: &str) -> Result<u16> {
        let tmp = self.tmp.clone();
        let w = self.writer();
        let schema_id = w
            .add_schema(datatype, "ros2msg", msgdef.as_bytes())
            .map_err(|e| Error::mcap(&tmp, format!("adding the schema of {topic}"), e))?;
        w.add_channel(schema_id, topic, "cdr", &BTreeMap::new())
            .map_err(|e| Error::mcap(&tmp, format!("adding channel {topic}"), e))
    }

    /// Writes one Foxglove message (see [`Self::add_foxglove_channel`]).
    pub fn write_foxglove<M: foxglove::Encode>(
        &mut self,
        (field, channel_id): (&str, u16),
        sequence: u32,
        log_time: u64,
        message: &M,
    ) -> Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        let encoded = message.encode(&mut buf).map_err(|e| Error::Shape {
            field: field.to_string(),
            expected: "a message the protobuf encoder accepts".into(),
            found: e.to_string(),
        });
        let written = encoded.and_then(|()| self.write_raw(channel_id, sequence, log_time, &buf));
        self.buf = buf;
        written
    }

    pub fn write_raw(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let tmp = self.tmp.clone();
        self.writer()
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(|e| Error::mcap(&tmp, "writing a message", e))
    }

    /// Encodes and writes one tensor message on `(field, channel_id)`
    /// (the field names the message in errors).
    pub fn write_tensor<T: Element>(
        &mut self,
        (field, channel_id): (&str, u16),
        sequence: u32,
        log_time: u64,
        id: u64,
        step: u32,
        shape: &[usize],
        values: &[T],
    ) -> Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        tensor::encode(&mut buf, id, step, shape, values).map_err(|detail| Error::Shape {
            field: field.to_string(),
            expected: "a rank 1-8 array whose length is the product of its shape".into(),
            found: detail,
        })?;
        let r = self.write_raw(channel_id, sequence, log_time, &buf);
        self.buf = buf;
        r
    }

    /// Writes the metadata record, the summary and the footer, syncs the file
    /// and renames it to the final path. Returns the final path.
    pub fn finish(mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<PathBuf> {
        let tmp = self.tmp.clone();
        let mut w = self.writer.take().expect("writer present until finish");
        w.write_metadata(&Metadata {
            name: name.to_string(),
            metadata,
        })
        .map_err(|e| Error::mcap(&tmp, "writing the metadata record", e))?;
        w.finish()
            .map_err(|e| Error::mcap(&tmp, "writing the summary", e))?;
        let file = w
            .into_inner()
            .into_inner()
            .map_err(|e| Error::io(&tmp, "flushing", e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(&tmp, "syncing", e))?;
        drop(file);
        std::fs::rename(&tmp, &self.path)
            .map_err(|e| Error::io(&tmp, format!("renaming to {}", self.path.display()), e))?;
        // Make the rename durable where the platform allows opening directories.
        if let Some(dir) = self.path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(self.path.clone())
    }
}

impl Drop for AtomicMcap {
    fn drop(&mut self) {
        if let Some(w) = self.writer.take() {
            // `into_inner` hands the stream back without writing a summary or
            // footer (the `mcap` writer's own drop would finish the file), so
            // an abandoned temporary file is recognisably incomplete.
            drop(w.into_inner());
        }
    }
}

/// Reads the messages of an unfinished MCAP file (one a killed writer left:
/// no summary, perhaps a torn last record) from the start, handing each
/// message and its channel's topic to `each` in file order. It stops
/// silently at the first record that is incomplete or fails its checks
/// (each chunk's CRC is checked before any of its messages is handed out,
/// and no record may claim more than [`MAX_CHUNK_BYTES`]); `each` returning
/// `false` stops it too. Only opening and reading the file are errors.
pub(crate) fn scan_unfinished(
    path: &Path,
    each: &mut dyn FnMut(&str, &MessageHeader, &[u8]) -> bool,
) -> Result<()> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut file = open_buffered(path)?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(MAX_CHUNK_BYTES as usize),
    );
    let mut topics: std::collections::HashMap<u16, String> = std::collections::HashMap::new();
    while let Some(event) = reader.next_event() {
        let Ok(event) = event else {
            break; // the torn tail, or a record that fails its checks
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = file
                    .read(reader.insert(need))
                    .map_err(|e| Error::io(path, "reading", e))?;
                reader.notify_read(n);
            }
            LinearReadEvent::Record { opcode, data } => match mcap::parse_record(opcode, data) {
                Ok(Record::Channel(c)) => {
                    topics.insert(c.id, c.topic);
                }
                Ok(Record::Message { header, data }) => {
                    if let Some(topic) = topics.get(&header.channel_id)
                        && !each(topic, &header, &data)
                    {
                        break;
                    }
                }
                Ok(_) => {}
                Err(_) => break,
            },
        }
    }
    Ok(())
}

/// An opened, validated MCAP file.
pub(crate) struct McapFile<R> {
    pub path: PathBuf,
    pub reader: R,
    pub summary: Summary,
    /// The file's length in bytes: no record may run past it.
    pub size: u64,
}

fn read_exact_at<R: Read + Seek>(
    r: &mut R,
    path: &Path,
    offset: u64,
    buf: &mut [u8],
    what: &str,
) -> Result<()> {
    r.seek(SeekFrom::Start(offset))
        .map_err(|e| Error::io(path, format!("seeking to {what}"), e))?;
    r.read_exact(buf).map_err(|e| {
        if e.kind() == ErrorKind::UnexpectedEof {
            Error::Truncated {
                path: path.to_path_buf(),
                detail: format!("the file ends inside {what}"),
            }
        } else {
            Error::io(path, format!("reading {what}"), e)
        }
    })
}

/// Checks the magic at both ends and reads the summary section.
/// A file opened for one of our readers, buffered; the error names it.
pub(crate) fn open_buffered(path: &Path) -> Result<BufReader<File>> {
    let f = File::open(path).map_err(|e| Error::io(path, "opening", e))?;
    Ok(BufReader::new(f))
}

/// The most uncompressed bytes a chunk may claim (our writers' chunks hold
/// a few megabytes).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Checks the CRC of one whole chunk record (opcode, length and body, as
/// read from the file) by decompressing it: a flipped byte in a frame is
/// then an error naming the file, not a silently different frame. No record
/// inside the chunk may be longer than `limit` (its uncompressed size), so a
/// corrupt length cannot ask for terabytes.
fn verify_chunk(record: &[u8], path: &Path, offset: u64, limit: usize) -> Result<()> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut lr = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit.max(64)),
    );
    let mut rest = record;
    let what = || format!("checking the CRC of the chunk at byte {offset}");
    while let Some(event) = lr.next_event() {
        match event.map_err(|e| Error::mcap(path, what(), e))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                lr.insert(n).copy_from_slice(&rest[..n]);
                lr.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { .. } => {}
        }
    }
    Ok(())
}

/// Opens and validates an MCAP file of ours and returns it with its
/// metadata record `metadata` (a file without one is not a `kind`).
pub(crate) fn open_kind<R: Read + Seek>(
    reader: R,
    path: &Path,
    metadata: &str,
    kind: &'static str,
) -> Result<(McapFile<R>, BTreeMap<String, String>)> {
    let mut file = open_mcap(reader, path)?;
    let meta = file.metadata(metadata)?.ok_or_else(|| Error::WrongKind {
        path: path.to_path_buf(),
        expected: kind,
        detail: format!("it has no `{metadata}` metadata record"),
    })?;
    Ok((file, meta))
}

pub(crate) fn open_mcap<R: Read + Seek>(mut r: R, path: &Path) -> Result<McapFile<R>> {
    let size = r
        .seek(SeekFrom::End(0))
        .map_err(|e| Error::io(path, "seeking to the end", e))?;
    let magic_len = mcap::MAGIC.len() as u64;
    if size < magic_len {
        return Err(Error::Truncated {
            path: path.to_path_buf(),
            detail: format!("the file is {size} bytes long, shorter than the 8-byte MCAP magic"),
        });
    }
    let mut head = [0u8; 8];
    read_exact_at(&mut r, path, 0, &mut head, "the start magic")?;
    if head != mcap::MAGIC {
        return Err(Error::NotMcap {
            path: path.to_path_buf(),
        });
    }
    // Header magic + footer record (1 + 8 + 20 bytes) + end magic.
    let min = 2 * magic_len + 29;
    let mut tail = [0u8; 8];
    if size < min {
        return Err(Error::Truncated {
            path: path.to_path_buf(),
            detail: format!(
                "the file is only {size} bytes long, too short for a footer and the end magic"
            ),
        });
    }
    read_exact_at(&mut r, path, size - magic_len, &mut tail, "the end magic")?;
    if tail != mcap::MAGIC {
        return Err(Error::Truncated {
            path: path.to_path_buf(),
            detail: "it does not end with the MCAP magic bytes".into(),
        });
    }
    r.seek(SeekFrom::Start(0))
        .map_err(|e| Error::io(path, "seeking to the start", e))?;
    let mut sr =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = sr.next_event() {
        match event.map_err(|e| Error::mcap(path, "reading the summary section", e))? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = r
                    .read(sr.insert(need))
                    .map_err(|e| Error::io(path, "reading the summary section", e))?;
                sr.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = r
                    .seek(to)
                    .map_err(|e| Error::io(path, "seeking in the summary section", e))?;
                sr.notify_seeked(pos);
            }
        }
    }
    let summary = sr.finish().ok_or_else(|| Error::Truncated {
        path: path.to_path_buf(),
        detail: "it has no summary section".into(),
    })?;
    if summary.stats.is_none() {
        return Err(Error::Truncated {
            path: path.to_path_buf(),
            detail: "its summary has no statistics record".into(),
        });
    }
    // The chunk index is read before any chunk: a chunk must lie inside
    // the file and decompress to a sane size, or a corrupt index would ask
    // for exabytes.
    for (i, c) in summary.chunk_indexes.iter().enumerate() {
        let end = c.chunk_start_offset.checked_add(c.chunk_length);
        let bad = if end.is_none_or(|e| e > size) {
            Some(format!(
                "chunk index {i}: the chunk at byte {} of {} bytes runs past the {size}-byte file",
                c.chunk_start_offset, c.chunk_length
            ))
        } else if c.compressed_size > c.chunk_length {
            Some(format!(
                "chunk index {i}: {} compressed bytes in a {}-byte chunk record",
                c.compressed_size, c.chunk_length
            ))
        } else if c.uncompressed_size > MAX_CHUNK_BYTES {
            Some(format!(
                "chunk index {i}: the chunk claims {} uncompressed bytes, more than the {MAX_CHUNK_BYTES} a chunk may hold",
                c.uncompressed_size
            ))
        } else {
            None
        };
        if let Some(detail) = bad {
            return Err(Error::Corrupt {
                path: path.to_path_buf(),
                topic: "chunk index".into(),
                detail,
            });
        }
    }
    Ok(McapFile {
        path: path.to_path_buf(),
        reader: r,
        summary,
        size,
    })
}

impl<R: Read + Seek> McapFile<R> {
    /// The metadata record called `name`, if the summary indexes one.
    pub fn metadata(&mut self, name: &str) -> Result<Option<BTreeMap<String, String>>> {
        let Some(index) = self
            .summary
            .metadata_indexes
            .iter()
            .find(|m| m.name == name)
            .cloned()
        else {
            return Ok(None);
        };
        let fits = index
            .offset
            .checked_add(index.length)
            .is_some_and(|e| e <= self.size);
        let len = usize::try_from(index.length)
            .ok()
            .filter(|_| fits)
            .ok_or_else(|| Error::Corrupt {
                path: self.path.clone(),
                topic: format!("metadata {name}"),
                detail: format!(
                    "the metadata index puts a {}-byte record at byte {}, past the {}-byte file",
                    index.length, index.offset, self.size
                ),
            })?;
        let mut buf = vec![0u8; len];
        read_exact_at(
            &mut self.reader,
            &self.path,
            index.offset,
            &mut buf,
            "a metadata record",
        )?;
        let corrupt = |detail: String| Error::Corrupt {
            path: self.path.clone(),
            topic: format!("metadata {name}"),
            detail,
        };
        if buf.len() < 9 {
            return Err(corrupt(
                "the metadata index points at a record shorter than 9 bytes".into(),
            ));
        }
        let body_len = u64::from_le_bytes(buf[1..9].try_into().expect("8 bytes"));
        let body = usize::try_from(body_len)
            .ok()
            .and_then(|n| n.checked_add(9))
            .and_then(|end| buf.get(9..end))
            .ok_or_else(|| corrupt("the record is longer than its index entry".into()))?;
        match mcap::read::parse_record(buf[0], body) {
            Ok(Record::Metadata(m)) if m.name == name => Ok(Some(m.metadata)),
            Ok(_) => Err(corrupt(
                "the metadata index does not point at this metadata record".into(),
            )),
            Err(e) => Err(Error::mcap(
                &self.path,
                format!("parsing metadata record {name}"),
                e,
            )),
        }
    }

    /// Number of messages on `topic` according to the summary statistics.
    pub fn message_count(&self, topic: &str) -> u64 {
        let stats = self.summary.stats.as_ref().expect("checked on open");
        self.summary
            .channels
            .values()
            .filter(|c| c.topic == topic)
            .map(|c| {
                stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0)
            })
            .sum()
    }
}

/// A cursor over the messages of `reader` (described by `summary`) with
/// `start <= log_time < end` (all when `None`), in log-time order, loading one
/// chunk at a time.
pub(crate) fn cursor<'a, R: Read + Seek>(
    reader: &'a mut R,
    path: &'a Path,
    summary: &Summary,
    range: Option<(u64, u64)>,
) -> Result<MessageCursor<'a, R>> {
    let mut options = IndexedReaderOptions::new();
    if let Some((start, end)) = range {
        options = options.starting_at(start).ending_before(end);
    }
    let indexed = IndexedReader::new_with_options(summary, options)
        .map_err(|e| Error::mcap(path, "indexing the chunks", e))?;
    let chunks = summary
        .chunk_indexes
        .iter()
        .filter_map(|c| {
            let data = c.compressed_data_offset().ok()?;
            Some((
                data,
                (c.chunk_start_offset, c.chunk_length, c.uncompressed_size),
            ))
        })
        .collect();
    Ok(MessageCursor {
        file: reader,
        path,
        reader: indexed,
        buf: Vec::new(),
        chunks,
    })
}

/// Streams messages from an indexed MCAP file, one decompressed chunk at a time.
pub(crate) struct MessageCursor<'a, R> {
    file: &'a mut R,
    path: &'a Path,
    reader: IndexedReader,
    buf: Vec<u8>,
    /// Compressed-data offset -> (chunk record start, record length,
    /// uncompressed size), to read and check each chunk whole.
    chunks: BTreeMap<u64, (u64, u64, u64)>,
}

impl<R: Read + Seek> MessageCursor<'_, R> {
    /// Calls `f` on the next message; `None` at the end.
    pub fn next_with<T>(
        &mut self,
        mut f: impl FnMut(&MessageHeader, &[u8]) -> Result<T>,
    ) -> Option<Result<T>> {
        loop {
            let (offset, length) = match self.reader.next_event() {
                None => return None,
                Some(Err(e)) => return Some(Err(Error::mcap(self.path, "reading messages", e))),
                Some(Ok(IndexedReadEvent::Message { header, data })) => {
                    return Some(f(&header, data));
                }
                Some(Ok(IndexedReadEvent::ReadChunkRequest { offset, length })) => (offset, length),
            };
            // The whole chunk record, checked, then its compressed data.
            let Some(&(start, len, unc)) = self.chunks.get(&offset) else {
                return Some(Err(Error::Truncated {
                    path: self.path.to_path_buf(),
                    detail: format!("no chunk index for the chunk data at byte {offset}"),
                }));
            };
            let inside = offset
                .checked_sub(start)
                .and_then(|o| usize::try_from(o).ok())
                .filter(|&o| o.checked_add(length).is_some_and(|e| e as u64 <= len));
            let (Some(skip), Ok(len)) = (inside, usize::try_from(len)) else {
                return Some(Err(Error::Truncated {
                    path: self.path.to_path_buf(),
                    detail: format!(
                        "the chunk index at byte {start} does not hold its data at byte {offset}"
                    ),
                }));
            };
            self.buf.resize(len, 0);
            if let Err(e) = read_exact_at(self.file, self.path, start, &mut self.buf, "a chunk") {
                return Some(Err(e));
            }
            if let Err(e) = verify_chunk(
                &self.buf,
                self.path,
                start,
                usize::try_from(unc).unwrap_or(usize::MAX),
            ) {
                return Some(Err(e));
            }
            if let Err(e) = self
                .reader
                .insert_chunk_record_data(offset, &self.buf[skip..skip + length])
            {
                return Some(Err(Error::mcap(self.path, "decoding a chunk", e)));
            }
        }
    }
}

/// Reads a required metadata field.
pub(crate) fn field<'m>(
    meta: &'m BTreeMap<String, String>,
    path: &Path,
    record: &'static str,
    key: &str,
) -> Result<&'m str> {
    meta.get(key)
        .map(String::as_str)
        .ok_or_else(|| Error::Metadata {
            path: path.to_path_buf(),
            record,
            field: key.to_string(),
            detail: "missing".into(),
        })
}

/// Reads and parses a required metadata field.
pub(crate) fn parse_field<T: std::str::FromStr>(
    meta: &BTreeMap<String, String>,
    path: &Path,
    record: &'static str,
    key: &str,
) -> Result<T>
where
    T::Err: std::fmt::Display,
{
    let s = field(meta, path, record, key)?;
    s.parse().map_err(|e: T::Err| Error::Metadata {
        path: path.to_path_buf(),
        record,
        field: key.to_string(),
        detail: format!("cannot parse `{s}`: {e}"),
    })
}

/// Reads and parses a required JSON metadata field.
pub(crate) fn json_field<T: serde::de::DeserializeOwned>(
    meta: &BTreeMap<String, String>,
    path: &Path,
    record: &'static str,
    key: &str,
) -> Result<T> {
    let s = field(meta, path, record, key)?;
    serde_json::from_str(s).map_err(|e| Error::Metadata {
        path: path.to_path_buf(),
        record,
        field: key.to_string(),
        detail: format!("invalid JSON: {e}"),
    })
}
