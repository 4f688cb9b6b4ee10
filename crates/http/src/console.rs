//! The web console: static files compiled into the binary (built from
//! `clients/console` by its `npm run build`, committed under
//! `crates/http/console/`, checked against a fresh build by the test
//! command), so `semmap serve` needs no second server and no CDN.

use axum::extract::Path;
use axum::response::{IntoResponse, Response};
use http::{HeaderValue, StatusCode, header};

use crate::status::problem;

/// (file, media type, content).
const ASSETS: &[(&str, &str, &[u8])] = &[
    ("app.js", "text/javascript; charset=utf-8", include_bytes!("../console/app.js")),
    ("app.css", "text/css; charset=utf-8", include_bytes!("../console/app.css")),
    ("yasgui.min.js", "text/javascript; charset=utf-8", include_bytes!("../console/yasgui.min.js")),
    ("yasgui.min.css", "text/css; charset=utf-8", include_bytes!("../console/yasgui.min.css")),
];

const INDEX: &str = include_str!("../console/index.html");

fn page(media: &'static str, body: &'static [u8]) -> Response {
    let mut r = (StatusCode::OK, body).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    r
}

/// `/`: the console's page.
pub async fn index() -> Response {
    let mut r = page("text/html; charset=utf-8", INDEX.as_bytes());
    // Everything the page loads is this server's: scripts, styles, calls.
    r.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; \
             font-src 'self' data:; frame-ancestors 'none'",
        ),
    );
    r
}

/// `/console/{file}`.
pub async fn asset(Path(file): Path<String>) -> Response {
    match ASSETS.iter().find(|(name, _, _)| *name == file) {
        Some((_, media, body)) => page(media, body),
        None => problem(StatusCode::NOT_FOUND, format!("/console/{file}: no such file in the console")),
    }
}
