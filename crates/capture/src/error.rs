//! Error types: reading ([`CaptureError`]), writing ([`WriteError`]) and recording
//! ([`RecorderError`]).

use std::io;
use std::path::PathBuf;

use crate::recorder::RecordSummary;

/// Why a capture could not be read. Every variant that concerns the file's content names the
/// byte offset (from the start of the capture) of the block or record at fault and the field.
///
/// A capture cut short (a file still being written, a recording stopped by a crash) is *not*
/// an error: the reader returns the complete packets and reports the cut in
/// [`TruncationInfo`](crate::TruncationInfo).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// Fewer than 4 bytes: not even the magic number is there.
    #[error(
        "capture is {len} bytes long: too short for a pcap or pcapng magic number (4 bytes expected)"
    )]
    TooShort {
        /// Length of the input in bytes.
        len: usize,
    },
    /// The first 4 bytes are neither a pcap nor a pcapng magic number.
    #[error(
        "not a pcap or pcapng capture: magic number {found:02x?} at byte offset 0; expected \
         a1b2c3d4 or a1b23c4d (pcap, either byte order) or 0a0d0d0a (pcapng)"
    )]
    UnknownFormat {
        /// The first four bytes, as they are in the file.
        found: [u8; 4],
    },
    /// A pcapng Section Header Block whose byte-order magic is not 0x1A2B3C4D in either order.
    #[error(
        "pcapng section header block at byte offset {offset}: byte-order magic {found:#010x}, \
         expected 0x1a2b3c4d (either byte order)"
    )]
    ByteOrderMagic {
        /// Byte offset of the block.
        offset: u64,
        /// The field as read in little-endian order.
        found: u32,
    },
    /// A pcap file header or pcapng section header with a major version this reader does not know.
    #[error(
        "{format} at byte offset {offset}: version {major}.{minor} is not supported (expected {expected})"
    )]
    UnsupportedVersion {
        /// Byte offset of the header.
        offset: u64,
        /// "pcap file header" or "pcapng section header block".
        format: &'static str,
        /// Major version read.
        major: u16,
        /// Minor version read.
        minor: u16,
        /// What is supported.
        expected: &'static str,
    },
    /// A pcapng block total length that cannot be right: smaller than the block's fixed part,
    /// not a multiple of 4, or above [`MAX_BLOCK_LEN`](crate::MAX_BLOCK_LEN).
    #[error(
        "pcapng {block} (type {block_type:#010x}) at byte offset {offset}: block total length \
         {length}: expected {expected}"
    )]
    BlockLength {
        /// Byte offset of the block.
        offset: u64,
        /// Block name, e.g. "enhanced packet block".
        block: &'static str,
        /// Block type code.
        block_type: u32,
        /// The block total length field.
        length: u32,
        /// What a valid length would be.
        expected: String,
    },
    /// The trailing copy of a pcapng block's total length differs from the leading one.
    #[error(
        "pcapng {block} (type {block_type:#010x}) at byte offset {offset}: trailing block total \
         length {trailing} differs from leading block total length {leading}"
    )]
    LengthMismatch {
        /// Byte offset of the block.
        offset: u64,
        /// Block name.
        block: &'static str,
        /// Block type code.
        block_type: u32,
        /// Leading block total length.
        leading: u32,
        /// Trailing block total length.
        trailing: u32,
    },
    /// A packet's captured length does not fit in its block, or exceeds
    /// [`MAX_CAPLEN`](crate::MAX_CAPLEN) in a classic pcap record.
    #[error(
        "{block} at byte offset {offset}: captured length {captured} bytes: expected at most {limit}"
    )]
    CapturedLength {
        /// Byte offset of the block or record.
        offset: u64,
        /// "pcap record", "enhanced packet block", ...
        block: &'static str,
        /// The captured length field.
        captured: u32,
        /// What bounds it.
        limit: String,
    },
    /// A pcapng option whose length runs past the end of its block.
    #[error(
        "pcapng {block} at byte offset {offset}: option code {code} at byte offset \
         {option_offset} with length {length} runs past the end of the block"
    )]
    BadOption {
        /// Byte offset of the block.
        offset: u64,
        /// Block name.
        block: &'static str,
        /// Option code.
        code: u16,
        /// Byte offset of the option.
        option_offset: u64,
        /// Option length field.
        length: u16,
    },
    /// A packet block names an interface that no Interface Description Block of its section
    /// defined.
    #[error(
        "pcapng {block} at byte offset {offset}: interface id {interface_id}, but the section \
         defines {defined} interface(s) so far"
    )]
    UnknownInterface {
        /// Byte offset of the packet block.
        offset: u64,
        /// Block name.
        block: &'static str,
        /// The interface id field.
        interface_id: u32,
        /// Number of interfaces defined in the section before this block.
        defined: usize,
    },
    /// An `if_tsresol` option outside 10^0..10^19 or 2^0..2^63 units per second.
    #[error(
        "pcapng interface description block at byte offset {offset}: if_tsresol {value:#04x}: \
         expected 0..=19 (10^-n s) or 0x80..=0xbf (2^-n s)"
    )]
    TimestampResolution {
        /// Byte offset of the Interface Description Block.
        offset: u64,
        /// The option value.
        value: u8,
    },
    /// A packet timestamp that is before 1970 or after 2554 once converted to nanoseconds.
    #[error(
        "{block} at byte offset {offset}: timestamp is outside what u64 nanoseconds since \
         1970-01-01 can hold (interface if_tsoffset {ts_offset_s} s)"
    )]
    TimestampRange {
        /// Byte offset of the packet block or record.
        offset: u64,
        /// Block name.
        block: &'static str,
        /// The interface's if_tsoffset, in seconds.
        ts_offset_s: i64,
    },
    /// The capture file could not be read.
    #[error("reading capture file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: io::Error,
    },
    /// A content error, with the file it was found in.
    #[error("capture file {path}: {source}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// The content error.
        source: Box<CaptureError>,
    },
    /// A later file of a rotated recording was given where its first file is needed.
    #[error(
        "{}: this is segment {index} of a rotated recording; give its first file ({}) to read the whole session",
        path.display(),
        first.display()
    )]
    LaterSegment {
        /// The file given.
        path: PathBuf,
        /// Its segment number (1, 2, ...).
        index: u32,
        /// What its first file is probably called.
        first: PathBuf,
    },
}

/// Why a datagram or header could not be written as pcapng.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// The payload does not fit in one UDP-over-IPv4 datagram.
    #[error(
        "UDP payload of {len} bytes is larger than the {max}-byte maximum of a UDP datagram over IPv4"
    )]
    PayloadTooLarge {
        /// Payload length in bytes.
        len: usize,
        /// [`MAX_UDP_PAYLOAD`](crate::MAX_UDP_PAYLOAD).
        max: usize,
    },
    /// The sink returned an error (the block may be partly written).
    #[error("writing pcapng block: {0}")]
    Io(#[from] io::Error),
}

/// What stopped a recorder's writer thread.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriterFailure {
    /// Opening or writing a capture file failed.
    #[error("{path}: {source}")]
    Write {
        /// The file being written (for sinks that are not files, the name the sink gave).
        path: PathBuf,
        /// The error.
        source: WriteError,
    },
    /// The writer thread panicked.
    #[error("writer thread panicked: {message}")]
    Panicked {
        /// The panic message, when it was a string.
        message: String,
    },
}

/// Why a recorder could not start or did not finish cleanly.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecorderError {
    /// A [`RecorderOptions`](crate::RecorderOptions) field is out of range.
    #[error("recorder option {field}: {problem}")]
    Options {
        /// The field name.
        field: &'static str,
        /// What is wrong and what is expected.
        problem: String,
    },
    /// The first capture file could not be created or its header written.
    #[error("opening capture file {path}: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// The error.
        source: WriteError,
    },
    /// The writer thread could not be started.
    #[error("starting the recorder writer thread: {0}")]
    Spawn(io::Error),
    /// The writer thread stopped on an error or a panic; what was written until then is
    /// valid and counted in `summary`.
    #[error("recording failed: {failure}; {summary}")]
    Writer {
        /// What stopped the writer.
        failure: WriterFailure,
        /// The counts up to the failure.
        summary: Box<RecordSummary>,
    },
}
