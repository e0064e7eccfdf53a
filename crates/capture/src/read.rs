//! Reading classic pcap and pcapng captures from a byte buffer (sans-IO).
//!
//! The container formats are parsed here; the link-layer, IPv4 and UDP headers by
//! [`crate::decode`] (etherparse). No allocation is sized by a length field read from the
//! file: packet data is borrowed from the input, and every length is checked against the
//! bytes actually present before it is used.

use std::path::Path;

use crate::datagram::{Datagram, DatagramRef};
use crate::decode::{Decoded, Skip, decode};
use crate::error::CaptureError;

/// Largest pcapng block accepted, in bytes (16 MiB, as Wireshark). A longer block is reported
/// as [`CaptureError::BlockLength`] rather than read.
pub const MAX_BLOCK_LEN: u32 = 16 * 1024 * 1024;
/// Largest captured length accepted in a classic pcap record, in bytes (256 KiB, Wireshark's
/// limit for ordinary link types). A longer record is [`CaptureError::CapturedLength`].
pub const MAX_CAPLEN: u32 = 256 * 1024;

const PCAP_MAGIC_US: u32 = 0xa1b2_c3d4;
const PCAP_MAGIC_NS: u32 = 0xa1b2_3c4d;
const PCAPNG_SHB: u32 = 0x0a0d_0d0a;
const PCAPNG_BOM: u32 = 0x1a2b_3c4d;
const BT_IDB: u32 = 1;
const BT_PB: u32 = 2;
const BT_SPB: u32 = 3;
const BT_EPB: u32 = 6;
use crate::write::EVENT_PREFIX;
const NANOS_PER_SEC: u64 = 1_000_000_000;

/// Byte order of a pcap file or a pcapng section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ByteOrder {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

impl ByteOrder {
    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            ByteOrder::Little => u16::from_le_bytes(b),
            ByteOrder::Big => u16::from_be_bytes(b),
        }
    }
    fn u32(self, b: [u8; 4]) -> u32 {
        match self {
            ByteOrder::Little => u32::from_le_bytes(b),
            ByteOrder::Big => u32::from_be_bytes(b),
        }
    }
    fn i64(self, b: [u8; 8]) -> i64 {
        match self {
            ByteOrder::Little => i64::from_le_bytes(b),
            ByteOrder::Big => i64::from_be_bytes(b),
        }
    }
}

/// The container format of a capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CaptureFormat {
    /// Classic libpcap format.
    Pcap {
        /// Byte order of the file.
        byte_order: ByteOrder,
        /// True for magic a1b23c4d (nanosecond timestamps), false for a1b2c3d4 (microseconds).
        nanosecond: bool,
    },
    /// pcapng; each section has its own byte order (see [`SectionInfo::byte_order`]).
    Pcapng,
}

/// One pcapng interface (or, for classic pcap, the file's single link).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InterfaceInfo {
    /// LINKTYPE_* value (e.g. 1 Ethernet, 101 raw IP, 113 Linux SLL, 276 Linux SLL2).
    pub linktype: u16,
    /// Snapshot length in bytes (0: no limit).
    pub snaplen: u32,
    /// Timestamp units per second: 10^n or 2^n from `if_tsresol` (default 10^6); for classic
    /// pcap 10^6 or 10^9.
    pub ts_units_per_sec: u64,
    /// `if_tsoffset`: seconds added to every timestamp of this interface (default 0).
    pub ts_offset_s: i64,
    /// `if_name`, if present.
    pub name: Option<String>,
    /// `if_description`, if present.
    pub description: Option<String>,
    /// `opt_comment` options of the interface, in file order.
    pub comments: Vec<String>,
}

/// One pcapng section (or, for classic pcap, the whole file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SectionInfo {
    /// Byte offset of the Section Header Block (0 for classic pcap).
    pub offset: u64,
    /// Byte order of the section.
    pub byte_order: ByteOrder,
    /// `opt_comment` options of the section header, in file order (e.g. plan and config hashes
    /// written by [`PcapngWriter`](crate::PcapngWriter)).
    pub comments: Vec<String>,
    /// `shb_userappl`: the application that wrote the section.
    pub user_application: Option<String>,
    /// `shb_hardware`.
    pub hardware: Option<String>,
    /// `shb_os`.
    pub os: Option<String>,
    /// Interfaces defined in the section, indexed by interface id.
    pub interfaces: Vec<InterfaceInfo>,
}

/// What the reader met besides the IPv4 UDP datagrams it returns. All counts are numbers of
/// packet records (pcap records, pcapng EPB/SPB/PB) unless said otherwise.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadStats {
    /// Packet records read in full (all kinds, including the skipped ones below).
    pub packet_records: u64,
    /// IPv4 UDP datagrams returned.
    pub udp_datagrams: u64,
    /// IPv6 packets (skipped).
    pub ipv6: u64,
    /// IPv4 fragments, first or later (skipped; the reader does not reassemble).
    pub ipv4_fragments: u64,
    /// Complete IPv4 packets that are not UDP (TCP, ICMP, ...; skipped).
    pub ipv4_not_udp: u64,
    /// Frames that are not IP (ARP, LLDP, netlink, ...; skipped).
    pub not_ip: u64,
    /// Frames whose headers are cut short (snapshot length) or invalid (skipped).
    pub malformed: u64,
    /// Frames on an interface whose link type this reader does not decode (skipped).
    pub unsupported_linktype: u64,
    /// pcapng blocks other than SHB/IDB/EPB/SPB/PB (name resolution, statistics, secrets,
    /// custom, unknown): number of blocks skipped.
    pub other_blocks: u64,
}

/// Where a capture that ends mid-block or mid-record was cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TruncationInfo {
    /// Byte offset where the incomplete block, record or header starts; everything before it
    /// was read.
    pub offset: u64,
    /// Length of the input in bytes.
    pub file_len: u64,
    /// Total length in bytes that the incomplete block or record declares, when its header was
    /// complete enough to say.
    pub declared_len: Option<u64>,
    /// Packet records read in full before the cut.
    pub packet_records: u64,
    /// IPv4 UDP datagrams returned before the cut.
    pub datagrams: u64,
}

/// A whole capture read into memory by [`read_capture`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Capture {
    /// Container format.
    pub format: CaptureFormat,
    /// Every IPv4 UDP datagram, in file order (not sorted by timestamp).
    pub datagrams: Vec<Datagram>,
    /// Sections and their interfaces (one for classic pcap).
    pub sections: Vec<SectionInfo>,
    /// What else was in the file.
    pub stats: ReadStats,
    /// `Some` when the input ends inside a block or record.
    pub truncated: Option<TruncationInfo>,
    /// Events recorded between the datagrams (see [`crate::PcapngEncoder::encode_datagram_with_event`]),
    /// in file order.
    pub events: Vec<CaptureEvent>,
}

/// Something recorded between two datagrams: the comment of the datagram after it, written by
/// [`crate::PcapngEncoder::encode_datagram_with_event`] (starting [`EVENT_PREFIX`]; other
/// packet comments are not events).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CaptureEvent {
    /// The index of the datagram it came just before (and is the comment of).
    pub before: usize,
    /// That datagram's timestamp, nanoseconds since the Unix epoch.
    pub timestamp_ns: u64,
    /// What, without the prefix (UTF-8; invalid sequences replaced).
    pub text: String,
}

/// The event text of an EPB's options, if one of its comments starts with [`EVENT_PREFIX`].
fn event_comment(order: ByteOrder, mut options: &[u8]) -> Option<String> {
    while options.len() >= 4 {
        let code = order.u16(arr(options, 0));
        let len = usize::from(order.u16(arr(options, 2)));
        let value = options.get(4..4 + len)?;
        if code == 0 {
            return None;
        }
        if code == 1
            && let Some(text) = value.strip_prefix(EVENT_PREFIX.as_bytes())
        {
            return Some(String::from_utf8_lossy(text).into_owned());
        }
        options = options.get(4 + ((len + 3) & !3)..)?;
    }
    None
}

/// Reads a pcap or pcapng capture held in memory.
///
/// Returns every IPv4 UDP datagram (other traffic is counted in [`ReadStats`]). A capture
/// that ends mid-block is returned with [`Capture::truncated`] set; content that cannot be
/// right (bad lengths, unknown interface, bad magic) is a [`CaptureError`] naming the byte
/// offset and field.
pub fn read_capture(bytes: &[u8]) -> Result<Capture, CaptureError> {
    let mut reader = CaptureReader::new(bytes)?;
    let mut datagrams = Vec::new();
    for d in reader.by_ref() {
        datagrams.push(d?.to_datagram());
    }
    Ok(Capture {
        format: reader.format(),
        datagrams,
        sections: reader.sections,
        stats: reader.stats,
        truncated: reader.truncated,
        events: reader.events,
    })
}

/// Reads the capture file at `path` with [`read_capture`]; errors name the file.
pub fn read_capture_file(path: impl AsRef<Path>) -> Result<Capture, CaptureError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| CaptureError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_capture(&bytes).map_err(|e| CaptureError::InFile {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

/// The segment number a rotated recording's file names in its section comment
/// (`segment N of a rotated recording`, see [`crate::SEGMENT_COMMENT`]); `None` for a first or
/// a lone file.
pub fn segment_index(capture: &Capture) -> Option<u32> {
    capture.sections.first()?.comments.iter().find_map(|c| {
        c.strip_prefix(crate::recorder::SEGMENT_COMMENT)?
            .split(' ')
            .next()?
            .parse()
            .ok()
    })
}

/// Reads a recording that may have been rotated: `path` (its first file) and the files after
/// it (`name.1.pcapng`, `name.2.pcapng`, ..., see [`crate::rotated_path`]) that say they are
/// its segments 1, 2, ..., as one capture (datagrams and events in order, sections of every
/// file). Returns the capture and the files read. A later segment given alone is an error
/// naming the first file.
pub fn read_capture_series(
    path: impl AsRef<Path>,
) -> Result<(Capture, Vec<std::path::PathBuf>), CaptureError> {
    let path = path.as_ref();
    let mut capture = read_capture_file(path)?;
    if let Some(index) = segment_index(&capture) {
        return Err(CaptureError::LaterSegment {
            path: path.to_path_buf(),
            index,
            first: first_of_series(path),
        });
    }
    let mut files = vec![path.to_path_buf()];
    for index in 1u32.. {
        let next = crate::rotated_path(path, index);
        if !next.is_file() {
            break;
        }
        let part = read_capture_file(&next)?;
        if segment_index(&part) != Some(index) {
            break;
        }
        let offset = capture.datagrams.len();
        capture.events.extend(part.events.into_iter().map(|mut e| {
            e.before += offset;
            e
        }));
        capture.datagrams.extend(part.datagrams);
        capture.sections.extend(part.sections);
        let (a, b) = (&mut capture.stats, part.stats);
        a.packet_records += b.packet_records;
        a.udp_datagrams += b.udp_datagrams;
        a.ipv6 += b.ipv6;
        a.ipv4_fragments += b.ipv4_fragments;
        a.ipv4_not_udp += b.ipv4_not_udp;
        a.not_ip += b.not_ip;
        a.malformed += b.malformed;
        a.unsupported_linktype += b.unsupported_linktype;
        a.other_blocks += b.other_blocks;
        capture.truncated = part.truncated.or(capture.truncated);
        files.push(next);
    }
    Ok((capture, files))
}

/// `run.3.pcapng` -> `run.pcapng` (the name a rotated recording's first file has).
fn first_of_series(path: &Path) -> std::path::PathBuf {
    let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
        return path.to_path_buf();
    };
    let parts: Vec<&str> = name.split('.').collect();
    let first = match parts.as_slice() {
        [stem @ .., index, ext] if !stem.is_empty() && index.parse::<u32>().is_ok() => {
            format!("{}.{ext}", stem.join("."))
        }
        [stem @ .., index] if !stem.is_empty() && index.parse::<u32>().is_ok() => stem.join("."),
        _ => name.to_string(),
    };
    path.with_file_name(first)
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Pcap { order: ByteOrder, nanosecond: bool },
    Pcapng { order: ByteOrder },
}

enum Step<'a> {
    Datagram(DatagramRef<'a>),
    Skipped,
    End,
}

/// Streaming reader over a capture in memory: an iterator of the IPv4 UDP datagrams it
/// holds, borrowing their payloads from the input (no copy, no per-packet allocation).
///
/// The iterator ends at the end of the input or at a cut (see
/// [`truncated`](Self::truncated)); after an error it yields that error once and then ends.
/// [`stats`](Self::stats) and [`sections`](Self::sections) grow as it advances.
#[derive(Debug, Clone)]
pub struct CaptureReader<'a> {
    data: &'a [u8],
    pos: usize,
    kind: Kind,
    sections: Vec<SectionInfo>,
    stats: ReadStats,
    truncated: Option<TruncationInfo>,
    events: Vec<CaptureEvent>,
    done: bool,
}

fn arr<const N: usize>(b: &[u8], at: usize) -> [u8; N] {
    let mut out = [0u8; N];
    out.copy_from_slice(&b[at..at + N]);
    out
}

fn text(value: &[u8]) -> String {
    let end = value.iter().rposition(|&c| c != 0).map_or(0, |i| i + 1);
    String::from_utf8_lossy(&value[..end]).into_owned()
}

fn block_name(block_type: u32) -> &'static str {
    match block_type {
        PCAPNG_SHB => "section header block",
        BT_IDB => "interface description block",
        BT_PB => "packet block",
        BT_SPB => "simple packet block",
        4 => "name resolution block",
        5 => "interface statistics block",
        BT_EPB => "enhanced packet block",
        10 => "decryption secrets block",
        _ => "block",
    }
}

/// Units per second for an `if_tsresol` byte, or `None` if out of range.
fn ts_units(tsresol: u8) -> Option<u64> {
    if tsresol & 0x80 == 0 {
        10u64.checked_pow(u32::from(tsresol))
    } else {
        1u64.checked_shl(u32::from(tsresol & 0x7f))
    }
}

/// `ts` units of `1/units` s, plus `offset_s` seconds, as ns since 1970.
fn ts_to_ns(ts: u64, units: u64, offset_s: i64) -> Option<u64> {
    let ns: i128 = match units {
        NANOS_PER_SEC => i128::from(ts),
        1_000_000 => i128::from(ts) * 1000,
        _ => (u128::from(ts) * u128::from(NANOS_PER_SEC) / u128::from(units)) as i128,
    };
    let total = ns + i128::from(offset_s) * i128::from(NANOS_PER_SEC);
    u64::try_from(total).ok()
}

impl<'a> CaptureReader<'a> {
    /// Detects the format from the magic number and prepares to read. Fails only when the
    /// input is shorter than 4 bytes or the magic is unknown; everything else is reported as
    /// the iterator advances.
    pub fn new(data: &'a [u8]) -> Result<Self, CaptureError> {
        let Some(magic) = data.get(..4) else {
            return Err(CaptureError::TooShort { len: data.len() });
        };
        let magic: [u8; 4] = arr(magic, 0);
        let le = u32::from_le_bytes(magic);
        let be = u32::from_be_bytes(magic);
        let kind = if le == PCAPNG_SHB {
            // The real byte order is known once the section header's BOM is read.
            Kind::Pcapng {
                order: ByteOrder::Little,
            }
        } else if le == PCAP_MAGIC_US || le == PCAP_MAGIC_NS {
            Kind::Pcap {
                order: ByteOrder::Little,
                nanosecond: le == PCAP_MAGIC_NS,
            }
        } else if be == PCAP_MAGIC_US || be == PCAP_MAGIC_NS {
            Kind::Pcap {
                order: ByteOrder::Big,
                nanosecond: be == PCAP_MAGIC_NS,
            }
        } else {
            return Err(CaptureError::UnknownFormat { found: magic });
        };
        Ok(CaptureReader {
            data,
            pos: 0,
            kind,
            sections: Vec::new(),
            stats: ReadStats::default(),
            truncated: None,
            events: Vec::new(),
            done: false,
        })
    }

    /// The container format.
    pub fn format(&self) -> CaptureFormat {
        match self.kind {
            Kind::Pcap { order, nanosecond } => CaptureFormat::Pcap {
                byte_order: order,
                nanosecond,
            },
            Kind::Pcapng { .. } => CaptureFormat::Pcapng,
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }

    /// Sections (and their interfaces) met so far.
    pub fn sections(&self) -> &[SectionInfo] {
        &self.sections
    }

    /// `Some` once the reader has met the cut of a truncated input.
    pub fn truncated(&self) -> Option<&TruncationInfo> {
        self.truncated.as_ref()
    }

    /// Byte offset of the next block or record to read.
    pub fn offset(&self) -> u64 {
        self.pos as u64
    }

    fn cut(&mut self, declared_len: Option<u64>) -> Step<'a> {
        self.truncated = Some(TruncationInfo {
            offset: self.pos as u64,
            file_len: self.data.len() as u64,
            declared_len,
            packet_records: self.stats.packet_records,
            datagrams: self.stats.udp_datagrams,
        });
        Step::End
    }

    fn packet(
        &mut self,
        linktype: u16,
        frame: &'a [u8],
        timestamp_ns: u64,
    ) -> Result<Step<'a>, CaptureError> {
        self.stats.packet_records += 1;
        let skip = match decode(linktype, frame) {
            Decoded::Udp { src, dst, payload } => {
                self.stats.udp_datagrams += 1;
                return Ok(Step::Datagram(DatagramRef {
                    timestamp_ns,
                    src,
                    dst,
                    payload,
                }));
            }
            Decoded::Skipped(skip) => skip,
        };
        let counter = match skip {
            Skip::Ipv6 => &mut self.stats.ipv6,
            Skip::Fragment => &mut self.stats.ipv4_fragments,
            Skip::NotUdp => &mut self.stats.ipv4_not_udp,
            Skip::NotIp => &mut self.stats.not_ip,
            Skip::Malformed => &mut self.stats.malformed,
            Skip::UnsupportedLinktype => &mut self.stats.unsupported_linktype,
        };
        *counter += 1;
        Ok(Step::Skipped)
    }

    fn step(&mut self) -> Result<Step<'a>, CaptureError> {
        match self.kind {
            Kind::Pcap { order, nanosecond } => self.step_pcap(order, nanosecond),
            Kind::Pcapng { order } => self.step_pcapng(order),
        }
    }

    fn step_pcap(&mut self, order: ByteOrder, nanosecond: bool) -> Result<Step<'a>, CaptureError> {
        let rest = &self.data[self.pos..];
        if self.sections.is_empty() {
            let Some(h) = rest.get(..24) else {
                return Ok(self.cut(Some(24)));
            };
            let major = order.u16(arr(h, 4));
            let minor = order.u16(arr(h, 6));
            if major != 2 {
                return Err(CaptureError::UnsupportedVersion {
                    offset: 0,
                    format: "pcap file header",
                    major,
                    minor,
                    expected: "2.x",
                });
            }
            let snaplen = order.u32(arr(h, 16));
            // The low 16 bits are the link type; the upper ones carry FCS information.
            let linktype = (order.u32(arr(h, 20)) & 0xffff) as u16;
            self.sections.push(SectionInfo {
                offset: 0,
                byte_order: order,
                comments: Vec::new(),
                user_application: None,
                hardware: None,
                os: None,
                interfaces: vec![InterfaceInfo {
                    linktype,
                    snaplen,
                    ts_units_per_sec: if nanosecond { NANOS_PER_SEC } else { 1_000_000 },
                    ts_offset_s: 0,
                    name: None,
                    description: None,
                    comments: Vec::new(),
                }],
            });
            self.pos = 24;
            return Ok(Step::Skipped);
        }
        if rest.is_empty() {
            return Ok(Step::End);
        }
        let Some(h) = rest.get(..16) else {
            return Ok(self.cut(None));
        };
        let ts_sec = u64::from(order.u32(arr(h, 0)));
        let ts_frac = u64::from(order.u32(arr(h, 4)));
        let caplen = order.u32(arr(h, 8));
        if caplen > MAX_CAPLEN {
            return Err(CaptureError::CapturedLength {
                offset: self.pos as u64,
                block: "pcap record",
                captured: caplen,
                limit: format!("{MAX_CAPLEN} (MAX_CAPLEN)"),
            });
        }
        let total = 16 + caplen as usize;
        let Some(frame) = rest.get(16..total) else {
            return Ok(self.cut(Some(total as u64)));
        };
        let linktype = self.sections[0].interfaces[0].linktype;
        // u32 seconds * 1e9 + fraction stays below 2^63: no overflow.
        let ts_ns = ts_sec * NANOS_PER_SEC + if nanosecond { ts_frac } else { ts_frac * 1000 };
        self.pos += total;
        self.packet(linktype, frame, ts_ns)
    }

    fn step_pcapng(&mut self, order: ByteOrder) -> Result<Step<'a>, CaptureError> {
        let offset = self.pos as u64;
        let rest = &self.data[self.pos..];
        if rest.is_empty() {
            return Ok(Step::End);
        }
        let Some(h) = rest.get(..8) else {
            return Ok(self.cut(None));
        };
        let mut order = order;
        let raw_type: [u8; 4] = arr(h, 0);
        // The SHB type code reads the same in both byte orders.
        let is_shb = u32::from_le_bytes(raw_type) == PCAPNG_SHB;
        if is_shb {
            let Some(bom) = rest.get(8..12) else {
                return Ok(self.cut(None));
            };
            let bom: [u8; 4] = arr(bom, 0);
            order = if u32::from_le_bytes(bom) == PCAPNG_BOM {
                ByteOrder::Little
            } else if u32::from_be_bytes(bom) == PCAPNG_BOM {
                ByteOrder::Big
            } else {
                return Err(CaptureError::ByteOrderMagic {
                    offset,
                    found: u32::from_le_bytes(bom),
                });
            };
        } else if self.sections.is_empty() {
            // Cannot happen: the magic check in `new` saw an SHB type at offset 0.
            return Err(CaptureError::UnknownFormat { found: raw_type });
        }
        let block_type = order.u32(raw_type);
        let length = order.u32(arr(h, 4));
        let name = block_name(block_type);
        let min_len: u32 = match block_type {
            PCAPNG_SHB => 28,
            BT_IDB => 20,
            BT_EPB | BT_PB => 32,
            BT_SPB => 16,
            _ => 12,
        };
        let bad_len = |expected: String| CaptureError::BlockLength {
            offset,
            block: name,
            block_type,
            length,
            expected,
        };
        if length < min_len {
            return Err(bad_len(format!("at least {min_len} bytes")));
        }
        if !length.is_multiple_of(4) {
            return Err(bad_len("a multiple of 4".to_string()));
        }
        if length > MAX_BLOCK_LEN {
            return Err(bad_len(format!(
                "at most {MAX_BLOCK_LEN} bytes (MAX_BLOCK_LEN)"
            )));
        }
        let len = length as usize;
        let Some(block) = rest.get(..len) else {
            return Ok(self.cut(Some(u64::from(length))));
        };
        let trailing = order.u32(arr(block, len - 4));
        if trailing != length {
            return Err(CaptureError::LengthMismatch {
                offset,
                block: name,
                block_type,
                leading: length,
                trailing,
            });
        }
        let body = &block[8..len - 4];
        self.pos += len;
        match block_type {
            PCAPNG_SHB => {
                self.kind = Kind::Pcapng { order };
                self.section_header(offset, order, body)?;
                Ok(Step::Skipped)
            }
            BT_IDB => {
                self.interface(offset, order, body)?;
                Ok(Step::Skipped)
            }
            BT_EPB | BT_PB => {
                let (if_id, caplen) = if block_type == BT_EPB {
                    (order.u32(arr(body, 0)), order.u32(arr(body, 12)))
                } else {
                    (u32::from(order.u16(arr(body, 0))), order.u32(arr(body, 12)))
                };
                let ts =
                    (u64::from(order.u32(arr(body, 4))) << 32) | u64::from(order.u32(arr(body, 8)));
                let room = body.len() - 20;
                if caplen as usize > room {
                    return Err(CaptureError::CapturedLength {
                        offset,
                        block: name,
                        captured: caplen,
                        limit: format!("{room} (block total length {length} less 32)"),
                    });
                }
                let frame = &body[20..20 + caplen as usize];
                let (linktype, units, ts_off) = self.iface(offset, name, if_id)?;
                let Some(ts_ns) = ts_to_ns(ts, units, ts_off) else {
                    return Err(CaptureError::TimestampRange {
                        offset,
                        block: name,
                        ts_offset_s: ts_off,
                    });
                };
                if block_type == BT_EPB {
                    let options = body.get(20 + ((caplen as usize + 3) & !3)..).unwrap_or(&[]);
                    if let Some(text) = event_comment(order, options) {
                        self.events.push(CaptureEvent {
                            before: self.stats.udp_datagrams as usize,
                            timestamp_ns: ts_ns,
                            text,
                        });
                    }
                }
                self.packet(linktype, frame, ts_ns)
            }
            BT_SPB => {
                let origlen = order.u32(arr(body, 0)) as usize;
                let (linktype, _, _) = self.iface(offset, name, 0)?;
                let snaplen = self.sections.last().map_or(0, |s| s.interfaces[0].snaplen);
                let mut caplen = origlen.min(body.len() - 4);
                if snaplen != 0 {
                    caplen = caplen.min(snaplen as usize);
                }
                let frame = &body[4..4 + caplen];
                self.packet(linktype, frame, 0)
            }
            _ => {
                self.stats.other_blocks += 1;
                Ok(Step::Skipped)
            }
        }
    }

    /// Events read so far (see [`Capture::events`]).
    pub fn events(&self) -> &[CaptureEvent] {
        &self.events
    }

    /// Link type, timestamp units/s and offset (s) of interface `if_id` of the current section.
    fn iface(
        &self,
        offset: u64,
        block: &'static str,
        if_id: u32,
    ) -> Result<(u16, u64, i64), CaptureError> {
        let ifaces = self.sections.last().map_or(&[][..], |s| &s.interfaces[..]);
        match ifaces.get(if_id as usize) {
            Some(i) => Ok((i.linktype, i.ts_units_per_sec, i.ts_offset_s)),
            None => Err(CaptureError::UnknownInterface {
                offset,
                block,
                interface_id: if_id,
                defined: ifaces.len(),
            }),
        }
    }

    fn section_header(
        &mut self,
        offset: u64,
        order: ByteOrder,
        body: &[u8],
    ) -> Result<(), CaptureError> {
        // body: BOM (4), major (2), minor (2), section length (8), options
        let major = order.u16(arr(body, 4));
        let minor = order.u16(arr(body, 6));
        if major != 1 {
            return Err(CaptureError::UnsupportedVersion {
                offset,
                format: "pcapng section header block",
                major,
                minor,
                expected: "1.x",
            });
        }
        let mut section = SectionInfo {
            offset,
            byte_order: order,
            comments: Vec::new(),
            user_application: None,
            hardware: None,
            os: None,
            interfaces: Vec::new(),
        };
        for_each_option(
            &body[16..],
            order,
            offset,
            offset + 24,
            "section header block",
            |code, value| match code {
                1 => section.comments.push(text(value)),
                2 => section.hardware = Some(text(value)),
                3 => section.os = Some(text(value)),
                4 => section.user_application = Some(text(value)),
                _ => {}
            },
        )?;
        self.sections.push(section);
        Ok(())
    }

    fn interface(
        &mut self,
        offset: u64,
        order: ByteOrder,
        body: &[u8],
    ) -> Result<(), CaptureError> {
        // body: link type (2), reserved (2), snaplen (4), options
        let mut iface = InterfaceInfo {
            linktype: order.u16(arr(body, 0)),
            snaplen: order.u32(arr(body, 4)),
            ts_units_per_sec: 1_000_000,
            ts_offset_s: 0,
            name: None,
            description: None,
            comments: Vec::new(),
        };
        let mut bad_tsresol = None;
        for_each_option(
            &body[8..],
            order,
            offset,
            offset + 16,
            "interface description block",
            |code, value| match code {
                1 => iface.comments.push(text(value)),
                2 => iface.name = Some(text(value)),
                3 => iface.description = Some(text(value)),
                9 => {
                    if let Some(&r) = value.first() {
                        match ts_units(r) {
                            Some(u) => iface.ts_units_per_sec = u,
                            None => bad_tsresol = Some(r),
                        }
                    }
                }
                14 if value.len() >= 8 => iface.ts_offset_s = order.i64(arr(value, 0)),
                _ => {}
            },
        )?;
        if let Some(value) = bad_tsresol {
            return Err(CaptureError::TimestampResolution { offset, value });
        }
        match self.sections.last_mut() {
            Some(s) => s.interfaces.push(iface),
            // Unreachable: the first block is always an SHB (checked above).
            None => return Err(CaptureError::UnknownFormat { found: [0; 4] }),
        }
        Ok(())
    }
}

/// Calls `f(code, value)` for each option in `opts` up to `opt_endofopt` or the end.
fn for_each_option(
    opts: &[u8],
    order: ByteOrder,
    block_offset: u64,
    opts_offset: u64,
    block: &'static str,
    mut f: impl FnMut(u16, &[u8]),
) -> Result<(), CaptureError> {
    let mut at = 0usize;
    while opts.len() - at >= 4 {
        let code = order.u16(arr(opts, at));
        let length = order.u16(arr(opts, at + 2));
        if code == 0 {
            break;
        }
        let start = at + 4;
        let end = start + usize::from(length);
        let Some(value) = opts.get(start..end) else {
            return Err(CaptureError::BadOption {
                offset: block_offset,
                block,
                code,
                option_offset: opts_offset + at as u64,
                length,
            });
        };
        f(code, value);
        // Values are padded to 32 bits; a missing final pad is tolerated.
        at = (end + 3) & !3;
        if at > opts.len() {
            break;
        }
    }
    Ok(())
}

impl<'a> Iterator for CaptureReader<'a> {
    type Item = Result<DatagramRef<'a>, CaptureError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            match self.step() {
                Ok(Step::Datagram(d)) => return Some(Ok(d)),
                Ok(Step::Skipped) => {}
                Ok(Step::End) => self.done = true,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamp_resolutions() {
        assert_eq!(ts_units(6), Some(1_000_000));
        assert_eq!(ts_units(9), Some(1_000_000_000));
        assert_eq!(ts_units(19), Some(10_000_000_000_000_000_000));
        assert_eq!(ts_units(20), None);
        assert_eq!(ts_units(0x80 | 10), Some(1024));
        assert_eq!(ts_units(0x80 | 63), Some(1 << 63));
        assert_eq!(ts_units(0x80 | 64), None);
        // 1.5 s in 2^-10 s units
        assert_eq!(ts_to_ns(1536, 1024, 0), Some(1_500_000_000));
        assert_eq!(ts_to_ns(3, 1_000_000, 10), Some(10_000_003_000));
        assert_eq!(ts_to_ns(0, 1_000_000, -1), None);
        assert_eq!(ts_to_ns(u64::MAX, 1, 0), None);
    }
}
