//! The monitor's server: a tokio runtime on its own threads serving the status page, the live
//! stream, `/metrics`, `/status`, and optionally a UDP JSON telemetry stream. Read-only: no
//! endpoint changes the session, and only `GET` is routed.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Serialize;
use tokio::sync::{broadcast, watch};

use crate::feed::Feed;
use crate::info::MonitorInfo;
use crate::record::{Counts, CycleRecord};
use crate::stats::HistogramSnapshot;

const INDEX_HTML: &str = include_str!("page/index.html");
const MONITOR_JS: &str = include_str!("page/monitor.js");

/// The default address of the HTTP side: loopback, port 8080.
pub const DEFAULT_LISTEN: SocketAddr = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 8080);

/// How the monitor runs.
#[derive(Debug, Clone, PartialEq)]
pub struct MonitorOptions {
    /// Where the HTTP side listens ([`DEFAULT_LISTEN`]; port 0 picks a free port); `None`: no
    /// HTTP side (UDP telemetry only).
    pub listen: Option<SocketAddr>,
    /// Whether `listen` may be an address other than loopback: without it such an address is
    /// refused ([`MonitorError::NotLoopback`]).
    pub allow_remote: bool,
    /// Where to send one JSON datagram per cycle record (for PlotJuggler's UDP server, JSON
    /// protocol); `None`: no telemetry.
    pub telemetry_udp: Option<SocketAddr>,
    /// Samples per second on the live stream (`/events`) and in the page's history, 1 to 100.
    pub stream_hz: f64,
    /// Samples kept for a page opened in the middle of a run (`/history`).
    pub history: usize,
    /// Worker threads of the runtime.
    pub worker_threads: usize,
}

impl Default for MonitorOptions {
    fn default() -> Self {
        Self {
            listen: Some(DEFAULT_LISTEN),
            allow_remote: false,
            telemetry_udp: None,
            stream_hz: 25.0,
            history: 10_000,
            worker_threads: 1,
        }
    }
}

/// Why the monitor could not start.
#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    /// A non-loopback address without [`MonitorOptions::allow_remote`].
    #[error(
        "monitor address {0} is not a loopback address: the monitor binds to loopback unless binding elsewhere is asked for explicitly"
    )]
    NotLoopback(SocketAddr),
    /// An option out of its range.
    #[error("monitor option {field}: {expected}")]
    Option {
        /// The option.
        field: &'static str,
        /// What was expected.
        expected: &'static str,
    },
    /// Binding the HTTP listener failed.
    #[error("monitor cannot listen on {addr}: {error}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The error.
        error: std::io::Error,
    },
    /// Binding the telemetry socket failed.
    #[error("telemetry cannot send to {addr}: {error}")]
    Telemetry {
        /// The target.
        addr: SocketAddr,
        /// The error.
        error: std::io::Error,
    },
    /// The runtime could not be built.
    #[error("monitor runtime: {0}")]
    Runtime(std::io::Error),
}

/// Counts of the tokio side.
#[derive(Default)]
struct SideCounts {
    stream_clients: AtomicU64,
    stream_lagged: AtomicU64,
    telemetry_sent: AtomicU64,
    telemetry_errors: AtomicU64,
}

struct AppState {
    feed: Feed,
    /// A simulator's own feed of ground truth (`experiment`), merged into the records shown.
    truth: Option<Feed>,
    info: MonitorInfo,
    plan_json: String,
    url: Option<String>,
    started: Instant,
    stream_hz: f64,
    samples: broadcast::Receiver<Arc<str>>,
    history: Mutex<VecDeque<Arc<str>>>,
    history_len: usize,
    side: SideCounts,
}

/// A running monitor. [`Monitor::stop`] (or dropping it) ends the streams, closes the
/// listener and joins the runtime's threads; it must be stopped from outside the monitor's
/// runtime (any ordinary thread).
pub struct Monitor {
    runtime: Option<tokio::runtime::Runtime>,
    stop: watch::Sender<bool>,
    server: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
    local_addr: Option<SocketAddr>,
    url: Option<String>,
    telemetry: Option<SocketAddr>,
    state: Arc<AppState>,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Monitor")
            .field("url", &self.url)
            .field("telemetry", &self.telemetry)
            .finish()
    }
}

/// A sample of the live stream, also kept in the history.
#[derive(Serialize)]
struct Sample<'a> {
    /// Seconds since the monitor started.
    t_s: f64,
    counts: &'a Counts,
    record: Option<&'a CycleRecord>,
    /// Records published since the previous sample.
    records_since: u64,
    published: u64,
    missed: u64,
    turnaround_counts: &'a [u64],
    stream_clients: u64,
}

#[derive(Serialize)]
struct TurnaroundJson<'a> {
    #[serde(flatten)]
    snapshot: &'a HistogramSnapshot,
    /// Upper bound of the bucket holding the median, µs.
    median_us_bound: Option<f64>,
    /// Upper bound of the bucket holding the 99th percentile, µs.
    p99_us_bound: Option<f64>,
}

#[derive(Serialize)]
struct RingJson {
    capacity: u64,
    published: u64,
    missed: u64,
}

#[derive(Serialize)]
struct StreamJson {
    hz: f64,
    clients: u64,
    lagged: u64,
    telemetry_sent: u64,
    telemetry_errors: u64,
}

#[derive(Serialize)]
struct StatusJson<'a> {
    title: &'a str,
    url: Option<&'a str>,
    uptime_s: f64,
    state: &'static str,
    counts: Counts,
    latest: Option<CycleRecord>,
    turnaround: TurnaroundJson<'a>,
    plan: Option<&'a crate::info::Fingerprint>,
    config: &'a [crate::info::Fingerprint],
    simulated: bool,
    correction: rsi_proto::CorrectionSpace,
    ring: RingJson,
    stream: StreamJson,
}

impl Monitor {
    /// Starts the monitor on its own runtime threads, reading `feed`. Returns once the
    /// listener is bound (so a bad address is an error here, and port 0 is resolved).
    ///
    /// Start it from a thread with the normal scheduler (before the real-time thread raises
    /// its priority): the runtime's threads inherit the creating thread's policy.
    pub fn start(
        feed: Feed,
        info: MonitorInfo,
        options: MonitorOptions,
    ) -> Result<Self, MonitorError> {
        Self::start_inner(feed, None, info, options)
    }

    /// As [`Monitor::start`], with a second feed that a simulator publishes its ground truth
    /// into (records with the IPOC and `true_deviation` / `true_force_n`; the other fields are
    /// not read): the latest truth is shown with the server's latest record wherever that
    /// record carries none of its own (the page, the stream, `/status`). For `experiment`,
    /// where the server loop and the simulated cell are different threads.
    pub fn start_with_truth(
        feed: Feed,
        truth: Feed,
        info: MonitorInfo,
        options: MonitorOptions,
    ) -> Result<Self, MonitorError> {
        Self::start_inner(feed, Some(truth), info, options)
    }

    fn start_inner(
        feed: Feed,
        truth: Option<Feed>,
        info: MonitorInfo,
        options: MonitorOptions,
    ) -> Result<Self, MonitorError> {
        if !(1.0..=100.0).contains(&options.stream_hz) {
            return Err(MonitorError::Option {
                field: "stream_hz",
                expected: "between 1 and 100 samples per second",
            });
        }
        if options.worker_threads == 0 {
            return Err(MonitorError::Option {
                field: "worker_threads",
                expected: "at least 1",
            });
        }
        if let Some(addr) = options.listen
            && !addr.ip().is_loopback()
            && !options.allow_remote
        {
            return Err(MonitorError::NotLoopback(addr));
        }
        let listener = options
            .listen
            .map(|addr| {
                let bind_err = |error| MonitorError::Bind { addr, error };
                let l = std::net::TcpListener::bind(addr).map_err(bind_err)?;
                l.set_nonblocking(true).map_err(bind_err)?;
                Ok::<_, MonitorError>(l)
            })
            .transpose()?;
        let local_addr = listener
            .as_ref()
            .map(|l| l.local_addr())
            .transpose()
            .map_err(MonitorError::Runtime)?;
        let url = local_addr.map(|a| format!("http://{a}/"));
        let telemetry_socket = options
            .telemetry_udp
            .map(|addr| {
                let local: SocketAddr = if addr.is_ipv4() {
                    (Ipv4Addr::UNSPECIFIED, 0).into()
                } else {
                    (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
                };
                let s = std::net::UdpSocket::bind(local)
                    .and_then(|s| s.set_nonblocking(true).map(|()| s))
                    .map_err(|error| MonitorError::Telemetry { addr, error })?;
                Ok::<_, MonitorError>((s, addr))
            })
            .transpose()?;

        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(options.worker_threads)
            .max_blocking_threads(1)
            .thread_name("monitor")
            .enable_io()
            .enable_time()
            .build()
            .map_err(MonitorError::Runtime)?;

        let (samples_tx, samples_rx) = broadcast::channel::<Arc<str>>(64);
        let plan_json = match &info.plan_curve {
            Some(c) => serde_json::to_string(c).unwrap_or_else(|_| "null".into()),
            None => "null".into(),
        };
        let state = Arc::new(AppState {
            feed,
            truth,
            info,
            plan_json,
            url: url.clone(),
            started: Instant::now(),
            stream_hz: options.stream_hz,
            samples: samples_rx,
            history: Mutex::new(VecDeque::with_capacity(options.history.min(1 << 16))),
            history_len: options.history,
            side: SideCounts::default(),
        });
        let (stop, stop_rx) = watch::channel(false);

        runtime.spawn(sampler(state.clone(), samples_tx, stop_rx.clone()));
        if let Some((socket, addr)) = telemetry_socket {
            let st = state.clone();
            let stop_rx = stop_rx.clone();
            runtime.spawn(async move {
                match tokio::net::UdpSocket::from_std(socket) {
                    Ok(s) => telemetry(st, s, addr, stop_rx).await,
                    Err(e) => tracing::warn!(error = %e, "telemetry socket unusable"),
                }
            });
        }
        let server = listener.map(|l| {
            let app = router(state.clone());
            let mut stop_rx = stop_rx;
            runtime.spawn(async move {
                let listener = tokio::net::TcpListener::from_std(l)?;
                axum::serve(listener, app)
                    .with_graceful_shutdown(async move {
                        let _ = stop_rx.wait_for(|s| *s).await;
                    })
                    .await
            })
        });
        Ok(Self {
            runtime: Some(runtime),
            stop,
            server,
            local_addr,
            url,
            telemetry: options.telemetry_udp,
            state,
        })
    }

    /// The address the HTTP side is bound to.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local_addr
    }

    /// The status page's URL (`http://ADDR/`).
    pub fn url(&self) -> Option<&str> {
        self.url.as_deref()
    }

    /// The line to print at startup, naming the URL and the endpoints (and the telemetry
    /// target).
    pub fn startup_line(&self) -> String {
        let mut parts = Vec::new();
        if let Some(url) = &self.url {
            parts.push(format!(
                "monitor: {url} (status page; {url}metrics Prometheus, {url}status JSON, {url}events live stream; read-only)"
            ));
        }
        if let Some(t) = self.telemetry {
            parts.push(format!(
                "telemetry: one JSON datagram per cycle to udp://{t}"
            ));
        }
        parts.join("; ")
    }

    /// Datagrams the telemetry stream sent, and sends that failed.
    pub fn telemetry_counts(&self) -> (u64, u64) {
        (
            self.state.side.telemetry_sent.load(Ordering::Relaxed),
            self.state.side.telemetry_errors.load(Ordering::Relaxed),
        )
    }

    /// Ends the streams, closes the listener and joins the runtime (within about 2 s).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        let _ = self.stop.send(true);
        if let Some(rt) = self.runtime.take() {
            if let Some(server) = self.server.take() {
                rt.block_on(async {
                    let _ = tokio::time::timeout(Duration::from_secs(2), server).await;
                });
            }
            rt.shutdown_timeout(Duration::from_millis(500));
        }
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl AppState {
    /// The record with the simulator's latest truth where it carries none.
    fn with_truth(&self, mut r: CycleRecord) -> CycleRecord {
        if let Some(t) = self.truth.as_ref().and_then(Feed::latest) {
            r.true_deviation = r.true_deviation.or(t.true_deviation);
            r.true_force_n = r.true_force_n.or(t.true_force_n);
        }
        r
    }

    fn latest(&self) -> Option<CycleRecord> {
        self.feed.latest().map(|r| self.with_truth(r))
    }
}

fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/index.html", get(index))
        .route("/monitor.js", get(script))
        .route("/metrics", get(metrics))
        .route("/status", get(status))
        .route("/plan", get(plan_curve))
        .route("/history", get(history))
        .route("/events", get(events))
        .fallback(|| async { (StatusCode::NOT_FOUND, "not found\n") })
        .with_state(state)
}

const NO_STORE: (header::HeaderName, &str) = (header::CACHE_CONTROL, "no-store");

fn json(body: String) -> Response {
    ([(header::CONTENT_TYPE, "application/json"), NO_STORE], body).into_response()
}

async fn index() -> Response {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8"), NO_STORE],
        INDEX_HTML,
    )
        .into_response()
}

async fn script() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            NO_STORE,
        ],
        MONITOR_JS,
    )
        .into_response()
}

async fn metrics(State(st): State<Arc<AppState>>) -> Response {
    let body = crate::metrics::render(&crate::metrics::Scrape {
        counts: st.feed.counts(),
        turnaround: st.feed.turnaround(),
        latest: st.feed.latest(),
        published: st.feed.published(),
        missed: st.feed.missed(),
        stream_clients: st.side.stream_clients.load(Ordering::Relaxed),
        stream_lagged: st.side.stream_lagged.load(Ordering::Relaxed),
        info: &st.info,
    });
    (
        [
            (header::CONTENT_TYPE, crate::metrics::CONTENT_TYPE),
            NO_STORE,
        ],
        body,
    )
        .into_response()
}

async fn status(State(st): State<Arc<AppState>>) -> Response {
    let counts = st.feed.counts();
    let hist = st.feed.turnaround();
    let us = |ns: Option<u64>| ns.map(|v| v as f64 / 1000.0);
    let body = StatusJson {
        title: &st.info.title,
        url: st.url.as_deref(),
        uptime_s: st.started.elapsed().as_secs_f64(),
        state: counts.state.name(),
        counts,
        latest: st.latest(),
        turnaround: TurnaroundJson {
            median_us_bound: us(hist.quantile_bound_ns(0.5)),
            p99_us_bound: us(hist.quantile_bound_ns(0.99)),
            snapshot: &hist,
        },
        plan: st.info.plan.as_ref(),
        config: &st.info.config,
        simulated: st.info.simulated,
        correction: st.info.correction,
        ring: RingJson {
            capacity: st.feed.capacity(),
            published: st.feed.published(),
            missed: st.feed.missed(),
        },
        stream: StreamJson {
            hz: st.stream_hz,
            clients: st.side.stream_clients.load(Ordering::Relaxed),
            lagged: st.side.stream_lagged.load(Ordering::Relaxed),
            telemetry_sent: st.side.telemetry_sent.load(Ordering::Relaxed),
            telemetry_errors: st.side.telemetry_errors.load(Ordering::Relaxed),
        },
    };
    json(serde_json::to_string(&body).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}")))
}

async fn plan_curve(State(st): State<Arc<AppState>>) -> Response {
    json(st.plan_json.clone())
}

async fn history(State(st): State<Arc<AppState>>) -> Response {
    let samples: Vec<Arc<str>> = match st.history.lock() {
        Ok(h) => h.iter().cloned().collect(),
        Err(_) => Vec::new(),
    };
    let mut body = String::with_capacity(samples.iter().map(|s| s.len() + 1).sum::<usize>() + 2);
    body.push('[');
    for (i, s) in samples.iter().enumerate() {
        if i > 0 {
            body.push(',');
        }
        body.push_str(s);
    }
    body.push(']');
    json(body)
}

/// Decrements the client count when a stream ends (the client went away or the monitor
/// stopped).
struct ClientGuard(Arc<AppState>);

impl Drop for ClientGuard {
    fn drop(&mut self) {
        self.0.side.stream_clients.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn events(State(st): State<Arc<AppState>>) -> impl IntoResponse {
    st.side.stream_clients.fetch_add(1, Ordering::Relaxed);
    let rx = st.samples.resubscribe();
    let guard = ClientGuard(st);
    let stream = futures_util::stream::unfold((rx, guard), |(mut rx, guard)| async move {
        loop {
            match rx.recv().await {
                Ok(s) => {
                    let ev = Event::default().event("sample").data(&*s);
                    return Some((Ok::<_, Infallible>(ev), (rx, guard)));
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    guard.0.side.stream_lagged.fetch_add(n, Ordering::Relaxed);
                }
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    });
    (
        [NO_STORE],
        Sse::new(stream).keep_alive(KeepAlive::default()),
    )
}

/// Samples the feed at `stream_hz`: one JSON sample to the stream's clients and, when a new
/// record arrived, to the history.
async fn sampler(
    st: Arc<AppState>,
    tx: broadcast::Sender<Arc<str>>,
    mut stop: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / st.stream_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut reader = st.feed.reader_from_oldest();
    let mut last: Option<CycleRecord> = None;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => break,
        }
        let start = reader.position();
        let mut newest = None;
        while let Some(r) = reader.next_record() {
            newest = Some(r);
        }
        let records_since = reader.position() - start;
        let fresh = newest.is_some();
        if let Some(r) = newest {
            last = Some(st.with_truth(r));
        }
        let counts = st.feed.counts();
        let hist = st.feed.turnaround();
        let sample = Sample {
            t_s: st.started.elapsed().as_secs_f64(),
            counts: &counts,
            record: last.as_ref(),
            records_since,
            published: st.feed.published(),
            missed: st.feed.missed(),
            turnaround_counts: &hist.counts,
            stream_clients: st.side.stream_clients.load(Ordering::Relaxed),
        };
        let Ok(text) = serde_json::to_string(&sample) else {
            continue;
        };
        let text: Arc<str> = text.into();
        if fresh
            && st.history_len > 0
            && let Ok(mut h) = st.history.lock()
        {
            if h.len() >= st.history_len {
                h.pop_front();
            }
            h.push_back(text.clone());
        }
        let _ = tx.send(text);
    }
}

/// One JSON datagram per record to `addr`, read from the ring every 10 ms.
async fn telemetry(
    st: Arc<AppState>,
    socket: tokio::net::UdpSocket,
    addr: SocketAddr,
    mut stop: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut reader = st.feed.reader();
    let mut buf = Vec::with_capacity(1024);
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => break,
        }
        while let Some(r) = reader.next_record() {
            buf.clear();
            if serde_json::to_writer(&mut buf, &r).is_err() {
                continue;
            }
            match socket.send_to(&buf, addr).await {
                Ok(_) => st.side.telemetry_sent.fetch_add(1, Ordering::Relaxed),
                Err(_) => st.side.telemetry_errors.fetch_add(1, Ordering::Relaxed),
            };
        }
    }
}
