//! Running `fsw-rsi serve` as a process in the end-to-end tests.

use std::io::{BufRead, BufReader, Read};
use std::net::SocketAddr;
use std::process::{Child, ChildStdout, Command, Stdio};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_fsw-rsi");

/// A running `fsw-rsi serve`, listening on a free loopback port.
pub struct ServeProcess {
    child: Child,
    stdout: BufReader<ChildStdout>,
    /// Where it listens (read from its first line of output).
    pub addr: SocketAddr,
}

impl ServeProcess {
    /// Starts `fsw-rsi serve --listen 127.0.0.1:0 --no-realtime` with `extra` arguments.
    pub fn start(extra: &[&str]) -> Self {
        let mut child = Command::new(BIN)
            .args(["serve", "--listen", "127.0.0.1:0", "--no-realtime"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start fsw-rsi serve");
        let mut stdout = BufReader::new(child.stdout.take().expect("piped stdout"));
        let mut line = String::new();
        stdout.read_line(&mut line).expect("read the first line");
        let addr = line
            .trim()
            .rsplit(' ')
            .next()
            .and_then(|a| a.parse().ok())
            .unwrap_or_else(|| panic!("no address in {line:?}"));
        Self {
            child,
            stdout,
            addr,
        }
    }

    /// Stops it with SIGINT (as Ctrl-C), checks it exits successfully, and returns the rest of
    /// its standard output (the summary).
    pub fn interrupt(mut self) -> String {
        // SAFETY: sending SIGINT to our own child process.
        unsafe {
            libc::kill(self.child.id() as i32, libc::SIGINT);
        }
        let status = self.child.wait().expect("wait for fsw-rsi serve");
        assert!(status.success(), "server exited with {status}");
        let mut rest = String::new();
        self.stdout
            .read_to_string(&mut rest)
            .expect("read the summary");
        rest
    }
}
