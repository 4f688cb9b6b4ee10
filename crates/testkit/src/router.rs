//! HAProxy in front of localizers, for tests and benches: the committed
//! `docs/haproxy.cfg` run as written, with only its `bind` address and its
//! `server` lines replaced by a free loopback port and the given
//! localizers, so the configuration the tests prove is the one the docs
//! hand to users.
//!
//! Where the binary is: `$SEMMAP_HAPROXY`, else `haproxy` in `/usr/sbin`,
//! `/usr/local/sbin` or on PATH (Debian's `haproxy` package, which the test
//! command installs).

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The `haproxy` binary to run, or why there is none.
pub fn haproxy_bin() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("SEMMAP_HAPROXY") {
        return Ok(PathBuf::from(p));
    }
    let mut dirs = vec![PathBuf::from("/usr/sbin"), PathBuf::from("/usr/local/sbin")];
    if let Some(paths) = std::env::var_os("PATH") {
        dirs.extend(std::env::split_paths(&paths));
    }
    dirs.into_iter().map(|d| d.join("haproxy")).find(|p| p.exists()).ok_or_else(|| {
        "no haproxy: the test command installs it (.ci/setup.sh: Debian's haproxy); or set SEMMAP_HAPROXY".into()
    })
}

/// The committed configuration, `docs/haproxy.cfg` of the workspace.
pub fn committed_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/haproxy.cfg")
}

/// `config` with its `bind` address set to `listen` and its `server` lines
/// replaced by one per backend (`host:port`), named `l1`, `l2`, … in order;
/// `None` if it has no `bind` line or no `server` line to replace.
pub fn configure(config: &str, listen: &str, backends: &[String]) -> Option<String> {
    let (mut bound, mut served) = (false, false);
    let mut out = String::new();
    for line in config.lines() {
        let indent = &line[..line.len() - line.trim_start().len()];
        let mut words = line.split_whitespace();
        match words.next() {
            Some("bind") => {
                let _old = words.next()?;
                let rest: Vec<&str> = words.collect();
                out.push_str(&format!("{indent}bind {listen} {}\n", rest.join(" ")));
                bound = true;
            }
            Some("server") => {
                // All the servers are written where the first one was.
                if !served {
                    for (i, b) in backends.iter().enumerate() {
                        out.push_str(&format!("{indent}server l{} {b}\n", i + 1));
                    }
                    served = true;
                }
            }
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    (bound && served).then_some(out)
}

/// A running HAProxy, stopped (SIGKILL) on drop.
pub struct Router {
    child: Option<Child>,
    port: u16,
    log: PathBuf,
}

impl Router {
    /// Check and start the committed configuration with its store of
    /// files under `dir`, in front of `backends` (`host:port` each), and
    /// wait (at most 10 s) until it accepts connections.
    pub fn start(dir: &Path, backends: &[String]) -> Result<Router, String> {
        let bin = haproxy_bin()?;
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let committed = committed_config();
        let text = std::fs::read_to_string(&committed).map_err(|e| format!("{}: {e}", committed.display()))?;
        let port = TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map_err(|e| e.to_string())?.port();
        let config = configure(&text, &format!("127.0.0.1:{port}"), backends)
            .ok_or_else(|| format!("{} has no bind or server line to set", committed.display()))?;
        let path = dir.join("haproxy.cfg");
        std::fs::write(&path, config).map_err(|e| format!("{}: {e}", path.display()))?;
        let log = dir.join("haproxy.log");
        let check = Command::new(&bin).arg("-c").arg("-f").arg(&path).output().map_err(|e| e.to_string())?;
        if !check.status.success() {
            return Err(format!("haproxy -c refused {}: {}", path.display(), String::from_utf8_lossy(&check.stderr)));
        }
        let out = std::fs::File::create(&log).map_err(|e| e.to_string())?;
        let child = Command::new(&bin)
            .arg("-db")
            .arg("-f")
            .arg(&path)
            .stdin(Stdio::null())
            .stdout(out.try_clone().map_err(|e| e.to_string())?)
            .stderr(out)
            .spawn()
            .map_err(|e| format!("starting {}: {e}", bin.display()))?;
        let mut router = Router { child: Some(child), port, log };
        let started = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            if let Some(Ok(Some(status))) = router.child.as_mut().map(|c| c.try_wait()) {
                return Err(format!("haproxy exited ({status}): {}", router.log_text()));
            }
            if started.elapsed() > Duration::from_secs(10) {
                return Err(format!("haproxy not accepting on 127.0.0.1:{port} after 10 s: {}", router.log_text()));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(router)
    }

    /// `http://127.0.0.1:PORT`, what gRPC clients connect to.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// HAProxy's CPU time (user + system), seconds.
    pub fn cpu_seconds(&self) -> f64 {
        self.child.as_ref().map_or(0.0, |c| crate::cpu_seconds_of(c.id()))
    }

    /// What HAProxy has logged (warnings: servers going down and up).
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Router {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_config_gets_the_given_address_and_servers() {
        let text = std::fs::read_to_string(committed_config()).unwrap();
        let backends = ["127.0.0.1:7001".to_string(), "127.0.0.1:7002".to_string()];
        let out = configure(&text, "127.0.0.1:7000", &backends).expect("a bind and a server line");
        let binds: Vec<&str> = out.lines().filter(|l| l.trim_start().starts_with("bind ")).collect();
        assert_eq!(binds, ["    bind 127.0.0.1:7000 proto h2"]);
        let servers: Vec<&str> = out.lines().filter(|l| l.trim_start().starts_with("server ")).collect();
        assert_eq!(servers, ["    server l1 127.0.0.1:7001", "    server l2 127.0.0.1:7002"]);
        // Everything else is the committed file's, line for line.
        let rest = |s: &str| -> Vec<String> {
            s.lines()
                .filter(|l| !l.trim_start().starts_with("bind ") && !l.trim_start().starts_with("server "))
                .map(str::to_string)
                .collect()
        };
        assert_eq!(rest(&out), rest(&text));
        assert!(out.contains("balance hdr(semmap-session-id)") && out.contains("hash-type consistent"));
        assert_eq!(configure("global\n", "x", &backends), None);
    }
}
