//! Hand-built captures for the tests, independent of the crate's writer and of etherparse:
//! pcap/pcapng containers in either byte order, link-layer framings, and IPv4/UDP packets
//! with checksums computed here.
#![allow(dead_code)]

use std::net::SocketAddrV4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    Le,
    Be,
}

impl Order {
    pub fn u16(self, v: u16) -> [u8; 2] {
        match self {
            Order::Le => v.to_le_bytes(),
            Order::Be => v.to_be_bytes(),
        }
    }
    pub fn u32(self, v: u32) -> [u8; 4] {
        match self {
            Order::Le => v.to_le_bytes(),
            Order::Be => v.to_be_bytes(),
        }
    }
    pub fn i64(self, v: i64) -> [u8; 8] {
        match self {
            Order::Le => v.to_le_bytes(),
            Order::Be => v.to_be_bytes(),
        }
    }
}

/// RFC 1071 ones'-complement sum of 16-bit words.
pub fn ones_sum(data: &[u8], mut acc: u32) -> u32 {
    let mut chunks = data.chunks_exact(2);
    for c in &mut chunks {
        acc += u32::from(u16::from_be_bytes([c[0], c[1]]));
    }
    if let [last] = chunks.remainder() {
        acc += u32::from(*last) << 8;
    }
    acc
}

pub fn fold(mut acc: u32) -> u16 {
    while acc > 0xffff {
        acc = (acc & 0xffff) + (acc >> 16);
    }
    acc as u16
}

/// An IPv4 (no options) + UDP packet with correct checksums.
pub fn ipv4_udp(src: SocketAddrV4, dst: SocketAddrV4, id: u16, payload: &[u8]) -> Vec<u8> {
    ipv4_packet(src, dst, id, 17, 0, &udp(src, dst, payload))
}

pub fn udp(src: SocketAddrV4, dst: SocketAddrV4, payload: &[u8]) -> Vec<u8> {
    let len = (8 + payload.len()) as u16;
    let mut u = Vec::new();
    u.extend_from_slice(&src.port().to_be_bytes());
    u.extend_from_slice(&dst.port().to_be_bytes());
    u.extend_from_slice(&len.to_be_bytes());
    u.extend_from_slice(&[0, 0]);
    u.extend_from_slice(payload);
    let mut pseudo = Vec::new();
    pseudo.extend_from_slice(&src.ip().octets());
    pseudo.extend_from_slice(&dst.ip().octets());
    pseudo.extend_from_slice(&[0, 17]);
    pseudo.extend_from_slice(&len.to_be_bytes());
    let mut c = !fold(ones_sum(&u, ones_sum(&pseudo, 0)));
    if c == 0 {
        c = 0xffff;
    }
    u[6..8].copy_from_slice(&c.to_be_bytes());
    u
}

/// An IPv4 header (no options) with protocol `proto` and flags/fragment field `frag`
/// (0x4000 = DF, 0x2000 = MF, low 13 bits = offset in 8-byte units), then `body`.
pub fn ipv4_packet(
    src: SocketAddrV4,
    dst: SocketAddrV4,
    id: u16,
    proto: u8,
    frag: u16,
    body: &[u8],
) -> Vec<u8> {
    let total = (20 + body.len()) as u16;
    let mut h = vec![0x45, 0];
    h.extend_from_slice(&total.to_be_bytes());
    h.extend_from_slice(&id.to_be_bytes());
    h.extend_from_slice(&frag.to_be_bytes());
    h.extend_from_slice(&[64, proto, 0, 0]);
    h.extend_from_slice(&src.ip().octets());
    h.extend_from_slice(&dst.ip().octets());
    let c = !fold(ones_sum(&h, 0));
    h[10..12].copy_from_slice(&c.to_be_bytes());
    h.extend_from_slice(body);
    h
}

/// A minimal IPv6 + UDP packet (checksum not filled in: the reader skips IPv6 anyway).
pub fn ipv6_udp(payload: &[u8]) -> Vec<u8> {
    let len = (8 + payload.len()) as u16;
    let mut p = vec![0x60, 0, 0, 0];
    p.extend_from_slice(&len.to_be_bytes());
    p.extend_from_slice(&[17, 64]);
    p.extend_from_slice(&[0; 15]);
    p.push(1); // ::1
    p.extend_from_slice(&[0; 15]);
    p.push(1);
    p.extend_from_slice(&[0xc0, 0x00, 0xc0, 0x01]);
    p.extend_from_slice(&len.to_be_bytes());
    p.extend_from_slice(&[0, 0]);
    p.extend_from_slice(payload);
    p
}

pub fn ethernet(ethertype: u16, vlan: Option<u16>, body: &[u8]) -> Vec<u8> {
    let mut f = vec![0x02, 0, 0, 0, 0, 0x01, 0x02, 0, 0, 0, 0, 0x02];
    if let Some(id) = vlan {
        f.extend_from_slice(&0x8100u16.to_be_bytes());
        f.extend_from_slice(&id.to_be_bytes());
    }
    f.extend_from_slice(&ethertype.to_be_bytes());
    f.extend_from_slice(body);
    // Ethernet minimum frame (60 bytes without FCS): the reader must ignore the padding.
    if f.len() < 60 {
        f.resize(60, 0);
    }
    f
}

/// Linux cooked v1: packet type, ARPHRD type, address length, address (8), protocol.
pub fn sll(hatype: u16, protocol: u16, body: &[u8]) -> Vec<u8> {
    let mut f = Vec::new();
    f.extend_from_slice(&0u16.to_be_bytes()); // PACKET_HOST
    f.extend_from_slice(&hatype.to_be_bytes());
    f.extend_from_slice(&6u16.to_be_bytes());
    f.extend_from_slice(&[0x02, 0, 0, 0, 0, 0x01, 0, 0]);
    f.extend_from_slice(&protocol.to_be_bytes());
    f.extend_from_slice(body);
    f
}

/// Linux cooked v2: protocol, reserved, ifindex, ARPHRD type, packet type, addr len, addr.
pub fn sll2(hatype: u16, protocol: u16, body: &[u8]) -> Vec<u8> {
    let mut f = Vec::new();
    f.extend_from_slice(&protocol.to_be_bytes());
    f.extend_from_slice(&[0, 0]);
    f.extend_from_slice(&3u32.to_be_bytes());
    f.extend_from_slice(&hatype.to_be_bytes());
    f.push(4); // PACKET_OUTGOING
    f.push(6);
    f.extend_from_slice(&[0x02, 0, 0, 0, 0, 0x01, 0, 0]);
    f.extend_from_slice(body);
    f
}

/// BSD loopback: address family in the given byte order.
pub fn null(order: Order, family: u32, body: &[u8]) -> Vec<u8> {
    let mut f = order.u32(family).to_vec();
    f.extend_from_slice(body);
    f
}

/// Classic pcap file.
pub struct Pcap {
    pub order: Order,
    pub nanosecond: bool,
    pub bytes: Vec<u8>,
}

impl Pcap {
    pub fn new(order: Order, nanosecond: bool, linktype: u32) -> Self {
        let mut b = Vec::new();
        let magic = if nanosecond { 0xa1b2_3c4d } else { 0xa1b2_c3d4 };
        b.extend_from_slice(&order.u32(magic));
        b.extend_from_slice(&order.u16(2));
        b.extend_from_slice(&order.u16(4));
        b.extend_from_slice(&order.u32(0)); // thiszone
        b.extend_from_slice(&order.u32(0)); // sigfigs
        b.extend_from_slice(&order.u32(65535));
        b.extend_from_slice(&order.u32(linktype));
        Pcap {
            order,
            nanosecond,
            bytes: b,
        }
    }

    /// Appends a record; `frac` is µs or ns depending on the file's resolution.
    pub fn record(&mut self, sec: u32, frac: u32, frame: &[u8]) -> &mut Self {
        let o = self.order;
        self.bytes.extend_from_slice(&o.u32(sec));
        self.bytes.extend_from_slice(&o.u32(frac));
        self.bytes.extend_from_slice(&o.u32(frame.len() as u32));
        self.bytes.extend_from_slice(&o.u32(frame.len() as u32));
        self.bytes.extend_from_slice(frame);
        self
    }
}

/// pcapng file built block by block, in either byte order (one per section).
pub struct Pcapng {
    pub order: Order,
    pub bytes: Vec<u8>,
    /// Start offsets of every block, for truncation tests.
    pub block_starts: Vec<usize>,
}

fn pad4(n: usize) -> usize {
    (n + 3) & !3
}

impl Pcapng {
    pub fn new() -> Self {
        Pcapng {
            order: Order::Le,
            bytes: Vec::new(),
            block_starts: Vec::new(),
        }
    }

    /// Encodes options (code, value) plus opt_endofopt.
    pub fn options(&self, opts: &[(u16, &[u8])]) -> Vec<u8> {
        let o = self.order;
        let mut b = Vec::new();
        for (code, value) in opts {
            b.extend_from_slice(&o.u16(*code));
            b.extend_from_slice(&o.u16(value.len() as u16));
            b.extend_from_slice(value);
            b.resize(b.len() + pad4(value.len()) - value.len(), 0);
        }
        if !opts.is_empty() {
            b.extend_from_slice(&[0, 0, 0, 0]);
        }
        b
    }

    /// Any block: type, length, body (padded to 4 here), length.
    pub fn block(&mut self, block_type: u32, body: &[u8]) -> &mut Self {
        let o = self.order;
        let total = (12 + pad4(body.len())) as u32;
        self.block_starts.push(self.bytes.len());
        self.bytes.extend_from_slice(&o.u32(block_type));
        self.bytes.extend_from_slice(&o.u32(total));
        self.bytes.extend_from_slice(body);
        self.bytes
            .resize(self.bytes.len() + pad4(body.len()) - body.len(), 0);
        self.bytes.extend_from_slice(&o.u32(total));
        self
    }

    /// Starts a section in byte order `order`.
    pub fn shb(&mut self, order: Order, opts: &[(u16, &[u8])]) -> &mut Self {
        self.order = order;
        let mut body = Vec::new();
        body.extend_from_slice(&order.u32(0x1a2b_3c4d));
        body.extend_from_slice(&order.u16(1));
        body.extend_from_slice(&order.u16(0));
        body.extend_from_slice(&order.i64(-1));
        body.extend_from_slice(&self.options(opts));
        self.block(0x0a0d_0d0a, &body)
    }

    pub fn idb(&mut self, linktype: u16, snaplen: u32, opts: &[(u16, &[u8])]) -> &mut Self {
        let o = self.order;
        let mut body = Vec::new();
        body.extend_from_slice(&o.u16(linktype));
        body.extend_from_slice(&o.u16(0));
        body.extend_from_slice(&o.u32(snaplen));
        body.extend_from_slice(&self.options(opts));
        self.block(1, &body)
    }

    /// Enhanced packet block with a raw timestamp in interface units.
    pub fn epb(&mut self, if_id: u32, ts: u64, frame: &[u8]) -> &mut Self {
        let o = self.order;
        let mut body = Vec::new();
        body.extend_from_slice(&o.u32(if_id));
        body.extend_from_slice(&o.u32((ts >> 32) as u32));
        body.extend_from_slice(&o.u32(ts as u32));
        body.extend_from_slice(&o.u32(frame.len() as u32));
        body.extend_from_slice(&o.u32(frame.len() as u32));
        body.extend_from_slice(frame);
        body.resize(pad4(body.len()), 0);
        // an epb_flags option (inbound), which the reader must step over
        body.extend_from_slice(&self.options(&[(2, &o.u32(1))]));
        self.block(6, &body)
    }

    pub fn spb(&mut self, frame: &[u8]) -> &mut Self {
        let o = self.order;
        let mut body = o.u32(frame.len() as u32).to_vec();
        body.extend_from_slice(frame);
        self.block(3, &body)
    }

    /// Obsolete packet block (type 2).
    pub fn pb(&mut self, if_id: u16, ts: u64, frame: &[u8]) -> &mut Self {
        let o = self.order;
        let mut body = Vec::new();
        body.extend_from_slice(&o.u16(if_id));
        body.extend_from_slice(&o.u16(0));
        body.extend_from_slice(&o.u32((ts >> 32) as u32));
        body.extend_from_slice(&o.u32(ts as u32));
        body.extend_from_slice(&o.u32(frame.len() as u32));
        body.extend_from_slice(&o.u32(frame.len() as u32));
        body.extend_from_slice(frame);
        self.block(2, &body)
    }
}

impl Default for Pcapng {
    fn default() -> Self {
        Self::new()
    }
}

pub fn addr(s: &str) -> SocketAddrV4 {
    s.parse().expect("test address")
}

/// Deterministic pseudo-random bytes (xorshift), for payloads.
pub fn bytes(seed: u64, len: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}
