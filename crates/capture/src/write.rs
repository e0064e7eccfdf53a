//! Writing pcapng: a sans-IO block encoder ([`PcapngEncoder`]) and a writer over any
//! [`Write`] ([`PcapngWriter`]).
//!
//! Files are little-endian pcapng 1.0 with one section and one interface of link type
//! LINKTYPE_RAW (101, raw IPv4) and `if_tsresol` = 9 (nanosecond timestamps). Each datagram is
//! one Enhanced Packet Block holding a synthesised IPv4 header (DF, TTL 64, identification
//! incrementing per datagram, header checksum) and UDP header (length, checksum over the
//! IPv4 pseudo-header), built with `etherparse`.

use std::io::Write;

use etherparse::{IpNumber, Ipv4Header, UdpHeader};

use crate::datagram::DatagramRef;
use crate::decode::LINKTYPE_RAW;
use crate::error::WriteError;

/// Largest UDP payload over IPv4, in bytes: 65535 − 20 (IPv4 header) − 8 (UDP header).
pub const MAX_UDP_PAYLOAD: usize = 65_507;
/// Snapshot length written in the Interface Description Block, in bytes: the largest IPv4
/// packet, so nothing is ever cut.
pub const SNAPLEN: u32 = 65_535;
/// IPv4 time-to-live written in the synthesised headers.
pub const IPV4_TTL: u8 = 64;

const SHB_TYPE: u32 = 0x0a0d_0d0a;
const IDB_TYPE: u32 = 1;
const EPB_TYPE: u32 = 6;
/// What a packet comment that carries an event starts with (see
/// [`PcapngEncoder::encode_datagram_with_event`]).
pub const EVENT_PREFIX: &str = "fsw-rsi: ";
/// The longest event text, bytes.
pub const MAX_EVENT_TEXT: usize = 1024;
const BOM: u32 = 0x1a2b_3c4d;
const OPT_COMMENT: u16 = 1;
const OPT_SHB_USERAPPL: u16 = 4;
const OPT_IF_NAME: u16 = 2;
const OPT_IF_DESCRIPTION: u16 = 3;
const OPT_IF_TSRESOL: u16 = 9;

/// Text of the Section Header and Interface Description Blocks.
///
/// Empty strings are left out of the file. An option value longer than 65,535 bytes (the
/// pcapng option length limit) is cut at a UTF-8 character boundary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PcapngHeader {
    /// Section comments (`opt_comment` in the SHB), one option each, e.g.
    /// `"plan sha256=…"`, `"config sha256=…"`. Wireshark shows them under
    /// Statistics → Capture File Properties; `capinfos` prints them.
    pub section_comments: Vec<String>,
    /// `shb_userappl`: the writing application, e.g. `"fsw-rsi serve 0.1.0"`.
    pub user_application: String,
    /// `if_name` of the single interface.
    pub interface_name: String,
    /// `if_description` of the single interface, e.g. `"RSI server 192.168.1.2:49152"`.
    pub interface_description: String,
}

impl Default for PcapngHeader {
    fn default() -> Self {
        PcapngHeader {
            section_comments: Vec::new(),
            user_application: format!("capture {}", env!("CARGO_PKG_VERSION")),
            interface_name: "rsi".to_string(),
            interface_description: String::new(),
        }
    }
}

fn pad4(n: usize) -> usize {
    (n + 3) & !3
}

fn put_u16(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

/// Appends a string option (skipped when empty), cut to the 16-bit length limit.
fn put_str_option(out: &mut Vec<u8>, code: u16, value: &str) {
    if value.is_empty() {
        return;
    }
    let mut end = value.len().min(usize::from(u16::MAX));
    while !value.is_char_boundary(end) {
        end -= 1;
    }
    put_option(out, code, &value.as_bytes()[..end]);
}

fn put_option(out: &mut Vec<u8>, code: u16, value: &[u8]) {
    put_u16(out, code);
    put_u16(out, value.len() as u16);
    out.extend_from_slice(value);
    out.resize(out.len() + pad4(value.len()) - value.len(), 0);
}

/// Starts a block at `out.len()`; returns its start for [`end_block`].
fn begin_block(out: &mut Vec<u8>, block_type: u32) -> usize {
    let start = out.len();
    put_u32(out, block_type);
    put_u32(out, 0); // total length, patched by end_block
    start
}

fn end_block(out: &mut Vec<u8>, start: usize) {
    let total = (out.len() - start + 4) as u32;
    out[start + 4..start + 8].copy_from_slice(&total.to_le_bytes());
    put_u32(out, total);
}

/// Sans-IO pcapng encoder: appends whole blocks to a byte buffer.
///
/// Keeps the IPv4 identification counter (incremented per datagram, wrapping at 65535).
#[derive(Debug, Clone, Default)]
pub struct PcapngEncoder {
    ip_identification: u16,
}

impl PcapngEncoder {
    /// An encoder whose first datagram gets IPv4 identification 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// An encoder whose first datagram gets IPv4 identification `first` (e.g. to continue a
    /// rotated recording).
    pub fn with_ip_identification(first: u16) -> Self {
        PcapngEncoder {
            ip_identification: first,
        }
    }

    /// The IPv4 identification the next datagram will get.
    pub fn next_ip_identification(&self) -> u16 {
        self.ip_identification
    }

    /// Appends a Section Header Block (little-endian, version 1.0, section length unknown)
    /// and the Interface Description Block of interface 0 (LINKTYPE_RAW, snaplen
    /// [`SNAPLEN`], `if_tsresol` 9). Returns the number of bytes appended.
    pub fn encode_header(&self, header: &PcapngHeader, out: &mut Vec<u8>) -> usize {
        let first = out.len();
        let shb = begin_block(out, SHB_TYPE);
        put_u32(out, BOM);
        put_u16(out, 1); // major
        put_u16(out, 0); // minor
        out.extend_from_slice(&(-1i64).to_le_bytes()); // section length: not known
        for c in &header.section_comments {
            put_str_option(out, OPT_COMMENT, c);
        }
        put_str_option(out, OPT_SHB_USERAPPL, &header.user_application);
        put_option(out, 0, &[]); // opt_endofopt
        end_block(out, shb);

        let idb = begin_block(out, IDB_TYPE);
        put_u16(out, LINKTYPE_RAW);
        put_u16(out, 0); // reserved
        put_u32(out, SNAPLEN);
        put_str_option(out, OPT_IF_NAME, &header.interface_name);
        put_str_option(out, OPT_IF_DESCRIPTION, &header.interface_description);
        put_option(out, OPT_IF_TSRESOL, &[9]);
        put_option(out, 0, &[]);
        end_block(out, idb);
        out.len() - first
    }

    /// Appends one Enhanced Packet Block (interface 0) holding `d` as an IPv4/UDP packet.
    /// Returns the number of bytes appended; on error nothing is appended and the IPv4
    /// identification is not consumed.
    pub fn encode_datagram(
        &mut self,
        d: DatagramRef<'_>,
        out: &mut Vec<u8>,
    ) -> Result<usize, WriteError> {
        self.encode_datagram_with_event(d, None, out)
    }

    /// As [`encode_datagram`](Self::encode_datagram), with an event that happened just before
    /// the datagram (e.g. the stop request that started a ramp-out) as the packet's comment
    /// (`opt_comment`, prefixed [`EVENT_PREFIX`]): Wireshark shows it, editcap keeps it in
    /// pcapng and drops it in pcap, [`read_capture`](crate::read_capture) returns it in
    /// [`Capture::events`](crate::Capture::events). At most [`MAX_EVENT_TEXT`] bytes.
    pub fn encode_datagram_with_event(
        &mut self,
        d: DatagramRef<'_>,
        event: Option<&str>,
        out: &mut Vec<u8>,
    ) -> Result<usize, WriteError> {
        if let Some(text) = event
            && text.len() > MAX_EVENT_TEXT
        {
            return Err(WriteError::PayloadTooLarge {
                len: text.len(),
                max: MAX_EVENT_TEXT,
            });
        }
        let too_large = || WriteError::PayloadTooLarge {
            len: d.payload.len(),
            max: MAX_UDP_PAYLOAD,
        };
        if d.payload.len() > MAX_UDP_PAYLOAD {
            return Err(too_large());
        }
        let mut ip = Ipv4Header::new(
            (UdpHeader::LEN + d.payload.len()) as u16,
            IPV4_TTL,
            IpNumber::UDP,
            d.src.ip().octets(),
            d.dst.ip().octets(),
        )
        .map_err(|_| too_large())?;
        ip.identification = self.ip_identification;
        ip.dont_fragment = true;
        ip.header_checksum = ip.calc_header_checksum();
        let udp = UdpHeader::with_ipv4_checksum(d.src.port(), d.dst.port(), &ip, d.payload)
            .map_err(|_| too_large())?;
        let ip_bytes = ip.to_bytes();
        let packet_len = ip_bytes.len() + UdpHeader::LEN + d.payload.len();

        let first = out.len();
        out.reserve(32 + pad4(packet_len));
        let epb = begin_block(out, EPB_TYPE);
        put_u32(out, 0); // interface id
        put_u32(out, (d.timestamp_ns >> 32) as u32);
        put_u32(out, d.timestamp_ns as u32);
        put_u32(out, packet_len as u32); // captured length
        put_u32(out, packet_len as u32); // original length
        out.extend_from_slice(&ip_bytes);
        out.extend_from_slice(&udp.to_bytes());
        out.extend_from_slice(d.payload);
        out.resize(out.len() + pad4(packet_len) - packet_len, 0);
        if let Some(text) = event {
            let mut comment = String::with_capacity(EVENT_PREFIX.len() + text.len());
            comment.push_str(EVENT_PREFIX);
            comment.push_str(text);
            put_str_option(out, OPT_COMMENT, &comment);
            put_option(out, 0, &[]); // opt_endofopt
        }
        end_block(out, epb);
        self.ip_identification = self.ip_identification.wrapping_add(1);
        Ok(out.len() - first)
    }
}

/// Writes a pcapng capture to `W`, one block per `write_all` of a prebuilt buffer, flushed
/// after every block, so that a file cut at any point is valid up to its last complete block.
///
/// For a file, pass the [`std::fs::File`] itself (not a `BufWriter`): then each block is one
/// `write(2)` and `flush` is free.
#[derive(Debug)]
pub struct PcapngWriter<W: Write> {
    sink: W,
    encoder: PcapngEncoder,
    buf: Vec<u8>,
    bytes_written: u64,
    datagrams_written: u64,
}

impl<W: Write> PcapngWriter<W> {
    /// Writes the section and interface header blocks to `sink` and flushes it.
    pub fn new(sink: W, header: &PcapngHeader) -> Result<Self, WriteError> {
        Self::with_encoder(sink, header, PcapngEncoder::new())
    }

    /// As [`new`](Self::new), with a given encoder (to continue the IPv4 identification
    /// sequence of a previous file).
    pub fn with_encoder(
        sink: W,
        header: &PcapngHeader,
        encoder: PcapngEncoder,
    ) -> Result<Self, WriteError> {
        let mut w = PcapngWriter {
            sink,
            encoder,
            buf: Vec::with_capacity(2048),
            bytes_written: 0,
            datagrams_written: 0,
        };
        w.encoder.encode_header(header, &mut w.buf);
        w.flush_buf()?;
        Ok(w)
    }

    fn flush_buf(&mut self) -> Result<(), WriteError> {
        let r = self
            .sink
            .write_all(&self.buf)
            .and_then(|()| self.sink.flush());
        let n = self.buf.len() as u64;
        self.buf.clear();
        r?;
        self.bytes_written += n;
        Ok(())
    }

    /// Writes one datagram with an event as its comment (see
    /// [`PcapngEncoder::encode_datagram_with_event`]); returns the block's size in bytes.
    pub fn write_datagram_with_event(
        &mut self,
        d: DatagramRef<'_>,
        event: Option<&str>,
    ) -> Result<usize, WriteError> {
        let n = self
            .encoder
            .encode_datagram_with_event(d, event, &mut self.buf)?;
        self.flush_buf()?;
        self.datagrams_written += 1;
        Ok(n)
    }

    /// Writes one datagram as an Enhanced Packet Block and flushes. Returns the block's size
    /// in bytes.
    pub fn write_datagram(&mut self, d: DatagramRef<'_>) -> Result<usize, WriteError> {
        let n = self.encoder.encode_datagram(d, &mut self.buf)?;
        self.flush_buf()?;
        self.datagrams_written += 1;
        Ok(n)
    }

    /// Bytes written so far, headers included.
    pub fn bytes_written(&self) -> u64 {
        self.bytes_written
    }

    /// Datagrams written so far.
    pub fn datagrams_written(&self) -> u64 {
        self.datagrams_written
    }

    /// The encoder (for its IPv4 identification counter).
    pub fn encoder(&self) -> &PcapngEncoder {
        &self.encoder
    }

    /// The sink.
    pub fn get_ref(&self) -> &W {
        &self.sink
    }

    /// The sink, mutably (writing to it directly breaks the file).
    pub fn get_mut(&mut self) -> &mut W {
        &mut self.sink
    }

    /// Gives back the sink. Nothing is buffered: every block was already written.
    pub fn into_inner(self) -> W {
        self.sink
    }
}
