//! Authentication of the semmap.v1 services: `authorization: Bearer TOKEN`
//! → the [`Caller`], attached to the request; a missing or unknown token
//! is UNAUTHENTICATED. A tower service around each API service rather than
//! a tonic interceptor, because a refusal must first read what the client
//! is still sending: answering an HTTP/1.1 (gRPC-Web) call before its body
//! is read makes hyper close the connection, and a client that sends its
//! next call on it (Node's keep-alive agent, after the user fixed the
//! token) fails with EPIPE.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use http_body_util::BodyExt;
use tonic::body::Body;
use tonic::server::NamedService;

use semmap_app::{Caller, Tokens};

/// The most of a refused call's body that is read before answering; a
/// larger one ends its connection (it is not worth keeping).
const DRAIN_BYTES: usize = 64 << 10;

/// One API service behind the tokens (`None`: authentication off, every
/// call is [`Caller::local`]).
#[derive(Clone)]
pub struct Authenticated<S> {
    inner: S,
    tokens: Option<Arc<Tokens>>,
}

impl<S> Authenticated<S> {
    /// `inner` behind `tokens`.
    pub fn new(inner: S, tokens: Option<Arc<Tokens>>) -> Self {
        Authenticated { inner, tokens }
    }
}

impl<S: NamedService> NamedService for Authenticated<S> {
    const NAME: &'static str = S::NAME;
}

type Answer<E> = Pin<Box<dyn Future<Output = Result<http::Response<Body>, E>> + Send>>;

impl<S> tower_service::Service<http::Request<Body>> for Authenticated<S>
where
    S: tower_service::Service<http::Request<Body>, Response = http::Response<Body>> + Send + 'static,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = S::Error;
    type Future = Answer<S::Error>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut req: http::Request<Body>) -> Self::Future {
        let header = req.headers().get(http::header::AUTHORIZATION).map(|v| v.to_str().unwrap_or(""));
        match semmap_app::authenticate(self.tokens.as_deref(), header) {
            Ok(caller) => {
                req.extensions_mut().insert::<Caller>(caller);
                Box::pin(self.inner.call(req))
            }
            Err(why) => Box::pin(async move {
                let body = http_body_util::Limited::new(req.into_body(), DRAIN_BYTES);
                let _ = tokio::time::timeout(Duration::from_secs(1), body.collect()).await;
                Ok(tonic::Status::unauthenticated(why).into_http())
            }),
        }
    }
}
