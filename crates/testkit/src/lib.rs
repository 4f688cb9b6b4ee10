//! Test support: the real `semmap serve` as a child process on
//! 127.0.0.1:0, for every integration test and bench that needs a server.
//!
//! The server prints `listening on ADDR` on stdout once it serves; [`Serve`]
//! starts it, waits (bounded) for that line and hands back a [`Server`] with
//! the address. Dropping a [`Server`] kills it (SIGKILL) and reaps it, so a
//! failing test leaves nothing running. Nothing here knows gRPC: callers
//! connect their own clients to [`Server::url`].
//!
//! In an integration test or bench of the root package (the macro names
//! that package's `CARGO_BIN_EXE_semmap`, which a doctest does not have):
//!
//! ```ignore
//! let dir = std::env::temp_dir().join("semmap-doc");
//! let server = semmap_testkit::serve!(&dir).arg("--max-sessions").arg("10").start().unwrap();
//! println!("{}", server.url());
//! ```

#![warn(missing_docs)]

pub mod nats;
pub mod router;

use std::ffi::OsString;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A [`Serve`] for the `semmap` binary of the calling crate's build
/// (`env!("CARGO_BIN_EXE_semmap")`, set for integration tests and benches
/// of the package that has the binary) on the data directory `$dir`.
#[macro_export]
macro_rules! serve {
    ($dir:expr) => {
        $crate::Serve::new(env!("CARGO_BIN_EXE_semmap"), $dir)
    };
}

/// Where the server's stderr goes.
#[derive(Clone, Debug)]
enum Stderr {
    Inherit,
    Capture,
    AppendTo(PathBuf),
}

/// How to start `semmap serve`: the binary, the data directory, extra
/// flags; always `--listen 127.0.0.1:0`.
#[derive(Clone, Debug)]
pub struct Serve {
    bin: PathBuf,
    data_dir: PathBuf,
    args: Vec<OsString>,
    log_level: String,
    stderr: Stderr,
    file_size_limit: Option<u64>,
    start_timeout: Duration,
    /// The subcommand: `serve` or `project`.
    command: &'static str,
}

/// Why a server did not start.
#[derive(Debug)]
pub enum StartError {
    /// It exited (or closed stdout) before printing its address.
    Exited {
        /// Its exit status.
        status: ExitStatus,
        /// What it wrote on stderr (when captured; empty otherwise).
        stderr: String,
    },
    /// It printed something else first.
    UnexpectedLine(String),
    /// No address within the start timeout; it was killed.
    Timeout(Duration),
    /// It could not be spawned at all.
    Spawn(std::io::Error),
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartError::Exited { status, stderr } => write!(f, "exit {status}: {stderr}"),
            StartError::UnexpectedLine(l) => write!(f, "printed {l:?} instead of its address"),
            StartError::Timeout(t) => write!(f, "no address within {t:?}"),
            StartError::Spawn(e) => write!(f, "cannot spawn: {e}"),
        }
    }
}

impl std::error::Error for StartError {}

impl Serve {
    /// `bin serve --listen 127.0.0.1:0 --data-dir DATA_DIR`, logging errors
    /// only, stderr inherited, 120 s to start.
    pub fn new(bin: impl AsRef<Path>, data_dir: impl AsRef<Path>) -> Serve {
        Serve {
            bin: bin.as_ref().to_path_buf(),
            data_dir: data_dir.as_ref().to_path_buf(),
            args: Vec::new(),
            log_level: "error".into(),
            stderr: Stderr::Inherit,
            file_size_limit: None,
            start_timeout: Duration::from_secs(120),
            command: "serve",
        }
    }

    /// `bin project …` instead of `bin serve …`: a projector (it needs
    /// `--cluster`).
    pub fn projector(mut self) -> Serve {
        self.command = "project";
        self
    }

    /// One more flag or value.
    pub fn arg(mut self, arg: impl Into<OsString>) -> Serve {
        self.args.push(arg.into());
        self
    }

    /// More flags and values.
    pub fn args<I: IntoIterator<Item = S>, S: Into<OsString>>(mut self, args: I) -> Serve {
        self.args.extend(args.into_iter().map(Into::into));
        self
    }

    /// `SEMMAP_LOG` (default `error`).
    pub fn log_level(mut self, level: &str) -> Serve {
        self.log_level = level.into();
        self
    }

    /// Keep stderr in memory ([`Server::stderr`], and in [`StartError`]).
    pub fn capture_stderr(mut self) -> Serve {
        self.stderr = Stderr::Capture;
        self
    }

    /// Append stderr to a file (kept across restarts).
    pub fn stderr_to(mut self, log: impl AsRef<Path>) -> Serve {
        self.stderr = Stderr::AppendTo(log.as_ref().to_path_buf());
        self
    }

    /// RLIMIT_FSIZE for the server, with SIGXFSZ ignored, so a write past
    /// it fails with EFBIG instead of killing the process (a full disk
    /// without a file system to fill).
    pub fn file_size_limit(mut self, bytes: u64) -> Serve {
        self.file_size_limit = Some(bytes);
        self
    }

    /// How long to wait for the address (default 120 s).
    pub fn start_timeout(mut self, timeout: Duration) -> Serve {
        self.start_timeout = timeout;
        self
    }

    /// Start it and wait for its address.
    pub fn start(self) -> Result<Server, StartError> {
        let mut cmd = Command::new(&self.bin);
        cmd.args([self.command, "--listen", "127.0.0.1:0", "--data-dir"])
            .arg(&self.data_dir)
            .args(&self.args)
            .env("SEMMAP_LOG", &self.log_level)
            .stdout(Stdio::piped());
        match &self.stderr {
            Stderr::Inherit => cmd.stderr(Stdio::inherit()),
            Stderr::Capture => cmd.stderr(Stdio::piped()),
            Stderr::AppendTo(log) => {
                let file =
                    std::fs::OpenOptions::new().create(true).append(true).open(log).map_err(StartError::Spawn)?;
                cmd.stderr(Stdio::from(file))
            }
        };
        if let Some(limit) = self.file_size_limit {
            use std::os::unix::process::CommandExt;
            // SAFETY: only async-signal-safe calls between fork and exec.
            unsafe {
                cmd.pre_exec(move || {
                    libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                    let r = libc::rlimit { rlim_cur: limit, rlim_max: limit };
                    if libc::setrlimit(libc::RLIMIT_FSIZE, &r) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        let spawned = Instant::now();
        let mut child = cmd.spawn().map_err(StartError::Spawn)?;
        let stderr = Arc::new(Mutex::new(String::new()));
        let mut drains = Vec::new();
        if let Some(mut err) = child.stderr.take() {
            let sink = stderr.clone();
            drains.push(std::thread::spawn(move || {
                // Read in pieces, so the text so far is there while it runs.
                let mut buf = [0u8; 4096];
                while let Ok(n) = err.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    sink.lock().unwrap_or_else(|p| p.into_inner()).push_str(&String::from_utf8_lossy(&buf[..n]));
                }
            }));
        }
        // The first line, on a helper thread so the wait is bounded; after
        // it, stdout is drained so the server never blocks on a full pipe.
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout is piped"));
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let n = stdout.read_line(&mut line).unwrap_or(0);
            let _ = tx.send((n, line));
            let _ = std::io::copy(&mut stdout, &mut std::io::sink());
        });
        let line = match rx.recv_timeout(self.start_timeout) {
            Ok((n, line)) if n > 0 => line,
            Ok(_) | Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                let status = child.wait().map_err(StartError::Spawn)?;
                for d in drains {
                    let _ = d.join();
                }
                let stderr = stderr.lock().unwrap_or_else(|p| p.into_inner()).clone();
                return Err(StartError::Exited { status, stderr });
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(StartError::Timeout(self.start_timeout));
            }
        };
        let listen_time = spawned.elapsed();
        let Some(addr) = line.trim().strip_prefix("listening on ").map(str::to_string) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(StartError::UnexpectedLine(line));
        };
        Ok(Server { child, addr, listen_time, spawned, stderr })
    }
}

/// A running `semmap serve`; killed (SIGKILL) and reaped when dropped.
#[derive(Debug)]
pub struct Server {
    child: Child,
    addr: String,
    listen_time: Duration,
    spawned: Instant,
    stderr: Arc<Mutex<String>>,
}

impl Server {
    /// `host:port` it listens on.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    /// `http://host:port`, for a gRPC channel.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// From spawn to the address line.
    pub fn listen_time(&self) -> Duration {
        self.listen_time
    }

    /// When it was spawned.
    pub fn spawned(&self) -> Instant {
        self.spawned
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether the process is still running (no crash, no exit).
    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// What it wrote on stderr so far (with [`Serve::capture_stderr`]).
    pub fn stderr(&self) -> String {
        self.stderr.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// SIGKILL and reap: a crash, as far as the server can tell.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, and wait for the exit (at most `within`): its status, or
    /// `None` if it is still running then (it is killed on drop).
    pub fn terminate(&mut self, within: Duration) -> Option<ExitStatus> {
        let pid = libc::pid_t::try_from(self.child.id()).expect("a pid fits pid_t");
        // SAFETY: kill(2) on our own child's pid, which is not reaped yet.
        unsafe { libc::kill(pid, libc::SIGTERM) };
        let started = Instant::now();
        while started.elapsed() < within {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// Server CPU time (user + system), seconds, from /proc (Linux).
    pub fn cpu_seconds(&self) -> f64 {
        cpu_seconds_of(self.child.id())
    }

    /// Resident set size, MiB, from /proc (Linux).
    pub fn rss_mib(&self) -> f64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).unwrap_or_default();
        status
            .lines()
            .find(|l| l.starts_with("VmRSS:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<f64>().ok())
            .unwrap_or(0.0)
            / 1024.0
    }
}

/// The `q` quantile (0–1) of `sorted` (ascending), the nearest rank
/// round((n − 1)·q); NaN when it is empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() as f64 - 1.0) * q).round() as usize]
}

/// CPU time (user + system) of process `pid`, seconds, from /proc (Linux);
/// 0 for a process that is gone.
pub fn cpu_seconds_of(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which may hold spaces) in parens.
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 =
        f.get(11).and_then(|u| u.parse().ok()).unwrap_or(0.0) + f.get(12).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    ticks / if hz > 0 { hz as f64 } else { 100.0 }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}
