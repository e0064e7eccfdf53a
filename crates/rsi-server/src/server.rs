//! The UDP loop around an [`RsiCore`]: one blocking socket on a dedicated thread.
//!
//! Why blocking and not tokio: one socket, one peer, strictly one reply per datagram. A blocking
//! `recv_from` on its own thread has nothing between the kernel's wake-up and our code; the
//! loopback benchmark (`cargo bench -p rsi-server --bench loopback`) compares it with a bare UDP
//! echo in the same run. Logging is kept off the per-datagram path: counters, a histogram that
//! does not allocate, and a summary every `summary_interval`; rejected, foreign and ignored
//! datagrams are logged at most once per `summary_interval` each (the first one at once).
//!
//! Hardening (docs/hardening.md):
//! - a session is locked to the address that started it; other addresses are counted as
//!   foreign and dropped, the session untouched;
//! - with `state_file`, the session's state is written to the file before every reply (one
//!   `pwrite` of [`STATE_RECORD_LEN`] bytes, no fsync: it must survive the process, not the
//!   machine); a restarted server resumes the controller's session from it without a jump;
//! - plans handed over with [`Server::plan_swaps`] (e.g. by [`spawn_plan_watcher`]) are taken
//!   only while no session is active, and take effect at the next session start.

use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use rsi_proto::engine::SessionSnapshot;
use rsi_proto::session::{Handled, Ignored, PlanSwap, RsiCore};

/// Which controller addresses are answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerFilter {
    /// Any address; a session is locked to the address that started it until it ends.
    Any,
    /// Only this address.
    Only(IpAddr),
}

/// Real-time settings, applied to the server thread when the OS allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeOptions {
    /// SCHED_FIFO priority (1..=99); 0 leaves the scheduler alone.
    pub fifo_priority: i32,
    /// Lock all memory (mlockall) so that no page fault delays a reply.
    pub lock_memory: bool,
    /// Pin the server thread to this CPU.
    pub cpu: Option<usize>,
}

impl Default for RealtimeOptions {
    fn default() -> Self {
        Self {
            fifo_priority: 80,
            lock_memory: true,
            cpu: None,
        }
    }
}

/// Settings of the UDP loop.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerOptions {
    /// Where to listen.
    pub listen: SocketAddr,
    /// Which controllers are answered.
    pub controller: ControllerFilter,
    /// With no datagram for this long, the session ends (the next one starts from zero).
    pub session_timeout: Duration,
    /// How often a summary line is logged.
    pub summary_interval: Duration,
    /// Real-time settings.
    pub realtime: RealtimeOptions,
    /// File the session state is kept in (written before every reply, read at start) so
    /// that a restarted server resumes the controller's session; `None`: not kept (a
    /// restarted server starts from zero).
    pub state_file: Option<PathBuf>,
}

impl Default for ServerOptions {
    fn default() -> Self {
        Self {
            listen: SocketAddr::from(([0, 0, 0, 0], 49152)),
            controller: ControllerFilter::Any,
            session_timeout: Duration::from_millis(500),
            summary_interval: Duration::from_secs(10),
            realtime: RealtimeOptions::default(),
            state_file: None,
        }
    }
}

/// Why the server could not start or went down.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// Binding or configuring the socket failed.
    #[error("cannot listen on {addr}: {error}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The error.
        error: std::io::Error,
    },
    /// Receiving failed for a reason other than a timeout.
    #[error("receive failed: {0}")]
    Receive(std::io::Error),
    /// The state file cannot be opened or read.
    #[error("{}: cannot use the state file: {error}", path.display())]
    StateFile {
        /// The file.
        path: PathBuf,
        /// The error.
        error: std::io::Error,
    },
}

/// Turnaround statistics, receive to send, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Turnaround {
    /// Replies measured.
    pub count: u64,
    /// µs.
    pub min_us: f64,
    /// µs.
    pub median_us: f64,
    /// µs.
    pub p99_us: f64,
    /// µs.
    pub max_us: f64,
}

/// What the server did, printed at shutdown.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ServerSummary {
    /// Datagrams received.
    pub received: u64,
    /// Replies sent (cycles answered).
    pub replied: u64,
    /// Datagrams rejected (not a usable telegram): no reply.
    pub rejected: u64,
    /// Datagrams from an address that is not the controller: dropped, session untouched.
    pub foreign: u64,
    /// Readable telegrams not answered (an older IPOC, an unconfirmed IPOC jump): session
    /// untouched.
    pub ignored: u64,
    /// State file writes that failed.
    pub state_write_errors: u64,
    /// Whether the server started by offering a saved session from the state file.
    pub state_loaded: bool,
    /// Replies whose send failed.
    pub send_errors: u64,
    /// Sessions that ended by a timeout.
    pub sessions_timed_out: u64,
    /// The session core's counters.
    pub core: rsi_proto::session::CoreCounters,
    /// The engine's counters.
    pub engine: rsi_proto::engine::EngineCounters,
    /// Receive-to-send time.
    pub turnaround: Turnaround,
}

impl std::fmt::Display for ServerSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = &self.turnaround;
        writeln!(
            f,
            "cycles {} (received {}, rejected {}, foreign {}, ignored {}, send errors {})",
            self.replied,
            self.received,
            self.rejected,
            self.foreign,
            self.ignored,
            self.send_errors
        )?;
        writeln!(
            f,
            "sessions {} (restarts {}, resumed {}, timed out {}, plan swaps {}), missed controller cycles {}, duplicates {}, replies missed by the controller {}",
            self.engine.sessions,
            self.engine.restarts,
            self.engine.resumes,
            self.sessions_timed_out,
            self.engine.plan_swaps,
            self.engine.missed_cycles,
            self.engine.duplicates,
            self.engine.replies_missed
        )?;
        writeln!(
            f,
            "envelope: out of range {}, held {}, limited total {}, limited rate {}",
            self.engine.out_of_range,
            self.engine.held,
            self.engine.limited_total,
            self.engine.limited_rate
        )?;
        write!(
            f,
            "turnaround receive->send: min {:.1} µs, median {:.1} µs, p99 {:.1} µs, max {:.1} µs ({} replies)",
            t.min_us, t.median_us, t.p99_us, t.max_us, t.count
        )
    }
}

/// Applies the real-time settings to the calling thread; returns a warning per setting the OS
/// refused.
pub fn apply_realtime(opts: &RealtimeOptions) -> Vec<String> {
    let mut warnings = Vec::new();
    #[cfg(target_os = "linux")]
    {
        if opts.lock_memory {
            // SAFETY: mlockall takes flags only and affects the whole process.
            let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            if r != 0 {
                warnings.push(format!(
                    "mlockall failed ({}): pages may be swapped out and delay a reply",
                    std::io::Error::last_os_error()
                ));
            }
        }
        if opts.fifo_priority > 0 {
            let param = libc::sched_param {
                sched_priority: opts.fifo_priority,
            };
            // SAFETY: pid 0 is the calling thread; param is a valid sched_param.
            let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            if r != 0 {
                warnings.push(format!(
                    "SCHED_FIFO priority {} refused ({}): running with the normal scheduler",
                    opts.fifo_priority,
                    std::io::Error::last_os_error()
                ));
            }
        }
        if let Some(cpu) = opts.cpu {
            // SAFETY: set is a zeroed cpu_set_t, CPU_SET writes within it; pid 0 = this thread.
            let r = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if r != 0 {
                warnings.push(format!(
                    "cannot pin to CPU {cpu} ({})",
                    std::io::Error::last_os_error()
                ));
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        if opts.lock_memory || opts.fifo_priority > 0 || opts.cpu.is_some() {
            warnings.push("real-time settings are only supported on Linux".into());
        }
    }
    warnings
}

/// A bound server, ready to run.
#[derive(Debug)]
pub struct Server {
    socket: UdpSocket,
    core: RsiCore,
    options: ServerOptions,
    state: Option<std::fs::File>,
    state_loaded: bool,
    swaps_tx: Sender<PlanSwap>,
    swaps_rx: Receiver<PlanSwap>,
}

/// Length of the state file's record, bytes.
pub const STATE_RECORD_LEN: usize = 8 + 8 * 4 + 8 * 6 * 4 + 8;
const STATE_MAGIC: &[u8; 8] = b"FSWRSIS1";

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The state file's record: magic, last IPOC, IPOC step, Delay count (u64::MAX: none), a
/// flags word, then last sent, held low, held high and the relative-mode sum (6 f64 each,
/// little endian), then an FNV-1a hash of all before it.
pub fn encode_state(s: &SessionSnapshot) -> [u8; STATE_RECORD_LEN] {
    let mut b = [0u8; STATE_RECORD_LEN];
    b[..8].copy_from_slice(STATE_MAGIC);
    let mut at = 8;
    let mut put = |b: &mut [u8; STATE_RECORD_LEN], v: u64| {
        b[at..at + 8].copy_from_slice(&v.to_le_bytes());
        at += 8;
    };
    put(&mut b, s.last_ipoc);
    put(&mut b, s.ipoc_step);
    put(&mut b, s.last_delay.unwrap_or(u64::MAX));
    put(&mut b, 1);
    for arr in [&s.last_sent, &s.held_lo, &s.held_hi, &s.sent_sum] {
        for v in arr {
            put(&mut b, v.to_bits());
        }
    }
    let h = fnv1a(&b[..STATE_RECORD_LEN - 8]);
    b[STATE_RECORD_LEN - 8..].copy_from_slice(&h.to_le_bytes());
    b
}

/// Reads a record written by [`encode_state`]; `None` when it is not one (empty file, torn
/// or foreign content).
pub fn decode_state(b: &[u8]) -> Option<SessionSnapshot> {
    if b.len() < STATE_RECORD_LEN || &b[..8] != STATE_MAGIC {
        return None;
    }
    let want = u64::from_le_bytes(b[STATE_RECORD_LEN - 8..STATE_RECORD_LEN].try_into().ok()?);
    if fnv1a(&b[..STATE_RECORD_LEN - 8]) != want {
        return None;
    }
    let word = |i: usize| -> u64 {
        let at = 8 + 8 * i;
        let mut w = [0u8; 8];
        w.copy_from_slice(&b[at..at + 8]);
        u64::from_le_bytes(w)
    };
    if word(3) != 1 {
        return None;
    }
    let arr = |k: usize| -> [f64; 6] {
        let mut a = [0.0; 6];
        for (i, v) in a.iter_mut().enumerate() {
            *v = f64::from_bits(word(4 + 6 * k + i));
        }
        a
    };
    let delay = word(2);
    Some(SessionSnapshot {
        last_ipoc: word(0),
        ipoc_step: word(1),
        last_delay: (delay != u64::MAX).then_some(delay),
        last_sent: arr(0),
        held_lo: arr(1),
        held_hi: arr(2),
        sent_sum: arr(3),
    })
}

fn open_state(path: &Path) -> Result<(std::fs::File, Option<SessionSnapshot>), ServerError> {
    let err = |error| ServerError::StateFile {
        path: path.to_owned(),
        error,
    };
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(err)?;
    let mut buf = [0u8; STATE_RECORD_LEN];
    let n = file.read_at(&mut buf, 0).map_err(err)?;
    Ok((file, decode_state(&buf[..n])))
}

/// Logs at most once per interval (the first event at once); counts what it held back.
#[derive(Debug)]
struct RateLimitedLog {
    last: Option<Instant>,
    held_back: u64,
}

impl RateLimitedLog {
    fn new() -> Self {
        Self {
            last: None,
            held_back: 0,
        }
    }

    /// Whether to log now; on true, `held_back()` tells how many were not logged before.
    fn ready(&mut self, interval: Duration) -> Option<u64> {
        let now = Instant::now();
        if self.last.is_none_or(|t| now.duration_since(t) >= interval) {
            self.last = Some(now);
            Some(std::mem::take(&mut self.held_back))
        } else {
            self.held_back += 1;
            None
        }
    }
}

/// How often the loop wakes up without traffic to check the shutdown flag and timeouts.
const POLL: Duration = Duration::from_millis(20);

impl Server {
    /// Binds the socket.
    pub fn bind(core: RsiCore, options: ServerOptions) -> Result<Self, ServerError> {
        let bind_err = |error| ServerError::Bind {
            addr: options.listen,
            error,
        };
        let socket = UdpSocket::bind(options.listen).map_err(bind_err)?;
        socket.set_read_timeout(Some(POLL)).map_err(bind_err)?;
        let mut core = core;
        let (state, state_loaded) = match &options.state_file {
            Some(path) => {
                let (file, saved) = open_state(path)?;
                let loaded = saved.is_some();
                if let Some(snap) = saved {
                    tracing::info!(
                        file = %path.display(),
                        ipoc = snap.last_ipoc,
                        "saved session found: resumed if the controller's next telegram continues it"
                    );
                    core.offer_resume(snap);
                }
                (Some(file), loaded)
            }
            None => (None, false),
        };
        let (swaps_tx, swaps_rx) = std::sync::mpsc::channel();
        Ok(Self {
            socket,
            core,
            options,
            state,
            state_loaded,
            swaps_tx,
            swaps_rx,
        })
    }

    /// Where plans are handed over to the running server (from any thread). A plan is taken
    /// only while no session is active and takes effect at the next session start (never in
    /// a resumed session); one that arrives during a session waits.
    pub fn plan_swaps(&self) -> Sender<PlanSwap> {
        self.swaps_tx.clone()
    }

    /// The address the socket is bound to (useful with port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Runs until `shutdown` is set and the correction has ramped out (or no controller is
    /// there to ramp out for). `on_datagram` sees every datagram received from the controller
    /// and every reply sent to it, with the controller's address and the time (for recording);
    /// it must not block.
    pub fn run(
        mut self,
        shutdown: &AtomicBool,
        mut on_datagram: impl FnMut(Direction, SocketAddr, &[u8], Instant),
    ) -> Result<ServerSummary, ServerError> {
        let mut buf = vec![0u8; 65536];
        let mut out: Vec<u8> = Vec::with_capacity(65536);
        let mut hist = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
            .expect("valid histogram bounds");
        hist.auto(false);
        let mut summary = ServerSummary {
            state_loaded: self.state_loaded,
            ..ServerSummary::default()
        };
        let mut log_rejected = RateLimitedLog::new();
        let mut log_foreign = RateLimitedLog::new();
        let mut log_ignored = RateLimitedLog::new();
        let mut log_state = RateLimitedLog::new();
        let interval = self.options.summary_interval;
        let mut peer: Option<SocketAddr> = None;
        let mut last_rx = Instant::now();
        let mut last_summary = Instant::now();
        let mut stopping = false;
        loop {
            if shutdown.load(Ordering::Relaxed) && !stopping {
                stopping = true;
                self.core.request_stop();
            }
            if stopping && (self.core.engine().stopped() || peer.is_none()) {
                break;
            }
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(r) => r,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    if peer.is_some() && last_rx.elapsed() >= self.options.session_timeout {
                        peer = None;
                        self.core.end_session();
                        summary.sessions_timed_out += 1;
                        tracing::info!(
                            "session ended: no telegram for {:?} (resumed if the controller's next telegram continues it)",
                            self.options.session_timeout
                        );
                    }
                    if peer.is_none() {
                        self.take_plan_swaps();
                    }
                    if last_summary.elapsed() >= self.options.summary_interval {
                        last_summary = Instant::now();
                        log_summary(&self.core, &summary);
                    }
                    continue;
                }
                // ICMP port unreachable from a previous reply shows up here on Linux.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(ServerError::Receive(e)),
            };
            let t0 = Instant::now();
            summary.received += 1;
            let allowed = match self.options.controller {
                ControllerFilter::Only(ip) => from.ip() == ip,
                ControllerFilter::Any => true,
            } && peer.is_none_or(|p| p == from);
            if !allowed {
                summary.foreign += 1;
                if let Some(held) = log_foreign.ready(interval) {
                    tracing::warn!(
                        from = %from,
                        session = ?peer,
                        not_logged_before = held,
                        total = summary.foreign,
                        "datagram from a foreign address dropped (session untouched)"
                    );
                }
                continue;
            }
            on_datagram(Direction::FromController, from, &buf[..n], t0);
            match self.core.handle(&buf[..n], &mut out) {
                Handled::Reply { output, .. } => {
                    peer = Some(from);
                    last_rx = t0;
                    if let Some(file) = &self.state
                        && let Some(snap) = self.core.snapshot()
                        && let Err(e) = file.write_all_at(&encode_state(&snap), 0)
                    {
                        summary.state_write_errors += 1;
                        if let Some(held) = log_state.ready(interval) {
                            tracing::warn!(error = %e, not_logged_before = held, "state file write failed");
                        }
                    }
                    if output.flags.new_session {
                        log_session_start(&output.flags, &self.core, from);
                    }
                    match self.socket.send_to(&out, from) {
                        Ok(_) => {
                            let t1 = Instant::now();
                            summary.replied += 1;
                            let _ = hist.record(((t1 - t0).as_nanos() as u64).max(1));
                            on_datagram(Direction::ToController, from, &out, t1);
                        }
                        Err(_) => summary.send_errors += 1,
                    }
                }
                Handled::NoReplyExpected { .. } => {
                    peer = Some(from);
                    last_rx = t0;
                }
                Handled::Ignored { ipoc, reason } => {
                    peer = Some(from);
                    last_rx = t0;
                    summary.ignored += 1;
                    if let Some(held) = log_ignored.ready(interval) {
                        let why = match reason {
                            Ignored::Stale => {
                                "telegram older than the session's last one (reordered or late): not answered"
                            }
                            Ignored::Unconfirmed => {
                                "IPOC jump: not answered until the next telegram confirms a controller restart"
                            }
                        };
                        tracing::warn!(
                            ipoc,
                            not_logged_before = held,
                            total = summary.ignored,
                            "{why}"
                        );
                    }
                }
                Handled::Rejected(e) => {
                    summary.rejected += 1;
                    if let Some(held) = log_rejected.ready(interval) {
                        tracing::warn!(
                            from = %from,
                            bytes = n,
                            error = %e,
                            not_logged_before = held,
                            total = summary.rejected,
                            "datagram rejected (no reply, session untouched)"
                        );
                    }
                }
                Handled::WriteFailed(e) => {
                    summary.rejected += 1;
                    tracing::error!(error = %e, "reply could not be written (none sent)");
                }
            }
            if last_summary.elapsed() >= self.options.summary_interval {
                last_summary = Instant::now();
                log_summary(&self.core, &summary);
            }
        }
        summary.core = *self.core.counters();
        summary.engine = *self.core.engine().counters();
        summary.turnaround = if hist.is_empty() {
            Turnaround::default()
        } else {
            let us = |v: u64| v as f64 / 1000.0;
            Turnaround {
                count: hist.len(),
                min_us: us(hist.min()),
                median_us: us(hist.value_at_quantile(0.5)),
                p99_us: us(hist.value_at_quantile(0.99)),
                max_us: us(hist.max()),
            }
        };
        Ok(summary)
    }
}

impl Server {
    fn take_plan_swaps(&mut self) {
        while let Ok(swap) = self.swaps_rx.try_recv() {
            tracing::info!(
                plan = swap.sha256(),
                "new plan taken (no session active): it takes effect at the next session start"
            );
            self.core.set_pending_plan(swap);
        }
    }
}

fn log_session_start(flags: &rsi_proto::engine::CycleFlags, core: &RsiCore, from: SocketAddr) {
    let e = core.engine().counters();
    if flags.resumed {
        tracing::info!(controller = %from, sessions = e.sessions, "session resumed: the correction ramps from the value the controller holds");
    } else if flags.restart {
        tracing::info!(controller = %from, restarts = e.restarts, "controller restart confirmed: new session, ramping in from zero");
    } else {
        tracing::info!(controller = %from, sessions = e.sessions, "session started: ramping in from zero");
    }
    if flags.plan_swapped {
        tracing::info!(
            plan_swaps = e.plan_swaps,
            "the new plan is in effect from this session"
        );
    }
}

/// Watches a plan file off the per-cycle path: every `interval` it looks at the file's
/// modification time and length; on a change it loads the plan, checks it with `prepare`
/// (e.g. [`PlanSwap::prepare`]: a plan whose axes the RECEIVE list cannot carry is refused)
/// and hands it to the server (see [`Server::plan_swaps`]). Refusals are logged; the server
/// keeps its plan. Stops when `stop` is set or the server is gone.
pub fn spawn_plan_watcher(
    path: PathBuf,
    interval: Duration,
    prepare: impl Fn(&plan::Plan) -> Result<PlanSwap, String> + Send + 'static,
    swaps: Sender<PlanSwap>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let stamp = |p: &Path| {
        std::fs::metadata(p)
            .ok()
            .map(|m| (m.modified().ok(), m.len()))
    };
    std::thread::Builder::new()
        .name("plan-watch".into())
        .spawn(move || {
            let mut seen = stamp(&path);
            while !stop.load(Ordering::Relaxed) {
                std::thread::sleep(interval);
                let now = stamp(&path);
                if now == seen || now.is_none() {
                    continue;
                }
                seen = now;
                let swap = plan::Plan::load(&path)
                    .map_err(|e| e.to_string())
                    .and_then(|p| prepare(&p));
                match swap {
                    Ok(swap) => {
                        tracing::info!(
                            file = %path.display(),
                            plan = swap.sha256(),
                            "plan file changed: loaded and checked; it takes effect at the next session start"
                        );
                        if swaps.send(swap).is_err() {
                            break;
                        }
                    }
                    Err(e) => tracing::warn!(
                        file = %path.display(),
                        "plan file changed but refused, the server keeps its plan: {e}"
                    ),
                }
            }
        })
}

/// Which way a datagram went (for recording).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Controller to us.
    FromController,
    /// Us to the controller.
    ToController,
}

fn log_summary(core: &RsiCore, s: &ServerSummary) {
    let e = core.engine().counters();
    tracing::info!(
        received = s.received,
        replied = s.replied,
        rejected = s.rejected,
        foreign = s.foreign,
        sessions = e.sessions,
        restarts = e.restarts,
        out_of_range = e.out_of_range,
        limited_rate = e.limited_rate,
        "rsi server running"
    );
}
