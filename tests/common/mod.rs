//! A real server on 127.0.0.1:0 over a data directory (RocksDB store and
//! step log, as `semmap serve` opens it), for integration tests.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use semmap_app::{Hub, HubConfig};
use semmap_grpc::ServiceConfig;
use semmap_store::Storage;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tonic::transport::Channel;

/// A running server.
pub struct Server {
    /// Where it listens.
    pub addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Server {
    /// Default limits.
    pub async fn start(dir: &Path) -> Server {
        Self::start_with(dir, HubConfig::default(), ServiceConfig::default()).await
    }

    /// Given limits.
    pub async fn start_with(dir: &Path, config: HubConfig, service: ServiceConfig) -> Server {
        // As `semmap serve` opens it: the store, and the step log beside it.
        let journal = semmap_app::Journal::open(&dir.join("journal"), semmap_app::Durability::Os).unwrap();
        let hub = Arc::new(Hub::open_with_log(Storage::open(dir).unwrap(), Some(Arc::new(journal)), config).unwrap());
        semmap_grpc::preload_bundled(&hub).unwrap();
        let listener = semmap_grpc::bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            semmap_grpc::serve(hub, listener, service, async {
                let _ = rx.await;
            })
            .await
            .unwrap();
        });
        Server { addr, stop: Some(tx), task: Some(task) }
    }

    /// A plaintext channel to it.
    pub async fn channel(&self) -> Channel {
        Channel::from_shared(format!("http://{}", self.addr)).unwrap().connect().await.unwrap()
    }

    /// Graceful stop; returns when the store is closed.
    pub async fn stop(mut self) {
        self.stop.take().unwrap().send(()).unwrap();
        self.task.take().unwrap().await.unwrap();
        // Blocking workers may still hold the hub for a moment.
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
}

fn dechunk(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut rest = body;
    while let Some(eol) = rest.windows(2).position(|w| w == b"\r\n") {
        let size = usize::from_str_radix(std::str::from_utf8(&rest[..eol]).unwrap().trim(), 16).unwrap();
        if size == 0 {
            break;
        }
        out.extend_from_slice(&rest[eol + 2..eol + 2 + size]);
        rest = &rest[eol + 2 + size + 2..];
    }
    out
}

/// One HTTP/1.1 request on a fresh connection: the head (lower case) and
/// the body (de-chunked).
pub async fn http1(addr: SocketAddr, request: Vec<u8>) -> (String, Vec<u8>) {
    let mut tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    tcp.write_all(&request).await.unwrap();
    let mut raw = Vec::new();
    tcp.read_to_end(&mut raw).await.unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8_lossy(&raw[..split]).to_lowercase();
    let body = raw[split + 4..].to_vec();
    let body = if head.contains("transfer-encoding: chunked") { dechunk(&body) } else { body };
    (head, body)
}

/// A Localize answer with its commit token checked (`<session id>@<lsn>`,
/// the LSN at least 1) and taken out: where a step lies in the step log
/// differs between runs of the same walk (other sessions' records, a
/// cluster's stream), everything else in the answer must not.
pub fn answer(mut r: semmap_grpc::pb::LocalizeResponse) -> semmap_grpc::pb::LocalizeResponse {
    let token = std::mem::take(&mut r.commit_token);
    let lsn = token.rsplit_once('@').and_then(|(_, lsn)| lsn.parse::<u64>().ok());
    assert!(lsn.is_some_and(|l| l >= 1), "step {}: commit token {token:?} is not <session id>@<lsn>", r.step);
    r
}
