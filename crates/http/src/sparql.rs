//! `/sparql` (SPARQL 1.1 Protocol, queries) and `/rdf-graph-store` (Graph
//! Store Protocol, GET): validate, call the hub on a blocking thread under
//! the admission control and the query limits, answer in the negotiated
//! format.

use axum::body::Body;
use axum::extract::{RawQuery, State};
use axum::response::{IntoResponse, Response};
use http::{HeaderMap, HeaderValue, Method, StatusCode, header};

use semmap_app::{Caller, HubError};
use semmap_store::query::{CancellationToken, Limits, QueryError, QueryOutput};

use crate::params::{form_pairs, negotiate, offered};
use crate::status::{problem, to_response};
use crate::{HttpFace, MAX_REQUEST_BYTES};

/// A query request's parameters, from the URL and (POST) the body.
#[derive(Default)]
struct QueryParams {
    query: Option<String>,
    update: bool,
    /// `default-graph-uri` and `named-graph-uri`: both narrow the one
    /// dataset (its default graph is the union of the graphs it has).
    graph_iris: Vec<String>,
    sessions: Vec<String>,
    ontologies: Vec<String>,
    timeout_ms: u32,
    row_limit: u32,
    /// `commit-token`: steps the query must see (LocalizeResponse's
    /// commit_token), as in the gRPC QueryRequest.
    commit_tokens: Vec<String>,
}

fn number(name: &str, value: &str) -> Result<u32, Response> {
    value
        .parse::<u32>()
        .map_err(|_| problem(StatusCode::BAD_REQUEST, format!("{name}: {value:?} is not a whole number")))
}

impl QueryParams {
    fn take(&mut self, pairs: Vec<(String, String)>) -> Result<(), Response> {
        for (k, v) in pairs {
            match k.as_str() {
                "query" => {
                    if self.query.is_some() {
                        return Err(problem(StatusCode::BAD_REQUEST, "query: given more than once; send exactly one"));
                    }
                    self.query = Some(v);
                }
                "update" | "using-graph-uri" | "using-named-graph-uri" => self.update = true,
                "default-graph-uri" | "named-graph-uri" => self.graph_iris.push(v),
                "session" => self.sessions.push(v),
                "ontology" => self.ontologies.push(v),
                "timeout-ms" => self.timeout_ms = number(&k, &v)?,
                "row-limit" => self.row_limit = number(&k, &v)?,
                "commit-token" => self.commit_tokens.push(v),
                // Other parameters (a client's cache buster, YASGUI's own)
                // are not the protocol's: ignored, as the protocol allows.
                _ => {}
            }
        }
        Ok(())
    }
}

fn caller(face: &HttpFace, headers: &HeaderMap) -> Result<Caller, Response> {
    let header = headers.get(header::AUTHORIZATION).map(|v| v.to_str().unwrap_or(""));
    semmap_app::authenticate(face.tokens.as_deref(), header).map_err(|why| problem(StatusCode::UNAUTHORIZED, why))
}

fn not_allowed(allow: &'static str, why: &str) -> Response {
    let mut r = problem(StatusCode::METHOD_NOT_ALLOWED, why);
    r.headers_mut().insert(header::ALLOW, HeaderValue::from_static(allow));
    r
}

async fn body_text(body: Body, what: &str) -> Result<String, Response> {
    let bytes = axum::body::to_bytes(body, MAX_REQUEST_BYTES).await.map_err(|_| {
        problem(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("{what}: the request body is larger than {MAX_REQUEST_BYTES} bytes"),
        )
    })?;
    String::from_utf8(bytes.to_vec())
        .map_err(|_| problem(StatusCode::BAD_REQUEST, format!("{what}: the body is not UTF-8")))
}

fn media_type(headers: &HeaderMap) -> String {
    let ct = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    ct.split(';').next().unwrap_or("").trim().to_ascii_lowercase()
}

/// `/sparql`.
pub async fn endpoint(
    State(face): State<HttpFace>,
    method: Method,
    headers: HeaderMap,
    RawQuery(url_query): RawQuery,
    body: Body,
) -> Response {
    match answer_query(face, method, headers, url_query, body).await {
        Ok(r) | Err(r) => r,
    }
}

async fn answer_query(
    face: HttpFace,
    method: Method,
    headers: HeaderMap,
    url_query: Option<String>,
    body: Body,
) -> Result<Response, Response> {
    if method != Method::GET && method != Method::POST && method != Method::HEAD {
        return Err(not_allowed("GET, POST", &format!("{method} /sparql: queries are GET or POST")));
    }
    let who = caller(&face, &headers)?;
    let url_query = url_query.unwrap_or_default();
    if url_query.len() > MAX_REQUEST_BYTES {
        return Err(problem(
            StatusCode::URI_TOO_LONG,
            format!("the URL's query is longer than {MAX_REQUEST_BYTES} bytes"),
        ));
    }
    let mut p = QueryParams::default();
    p.take(form_pairs(&url_query).map_err(|e| problem(StatusCode::BAD_REQUEST, e))?)?;
    if method == Method::POST {
        match media_type(&headers).as_str() {
            "application/x-www-form-urlencoded" => {
                let text = body_text(body, "form").await?;
                p.take(form_pairs(&text).map_err(|e| problem(StatusCode::BAD_REQUEST, e))?)?;
            }
            "application/sparql-query" => {
                if p.query.is_some() {
                    return Err(problem(
                        StatusCode::BAD_REQUEST,
                        "query: given in the URL and as the application/sparql-query body; send one",
                    ));
                }
                p.query = Some(body_text(body, "query").await?);
            }
            "application/sparql-update" => p.update = true,
            other => {
                return Err(problem(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    format!(
                        "Content-Type {other:?}: POST a query as application/x-www-form-urlencoded \
                         (query=...) or as application/sparql-query"
                    ),
                ));
            }
        }
    }
    if p.update {
        return Err(problem(
            StatusCode::BAD_REQUEST,
            "update: this endpoint is read-only; maps change only through the Localize and ImportMap RPCs",
        ));
    }
    let Some(text) = p.query.take() else {
        return Err(problem(StatusCode::BAD_REQUEST, "query: missing; send ?query=SELECT ... (GET) or a POST"));
    };
    if text.len() > MAX_REQUEST_BYTES {
        return Err(problem(StatusCode::PAYLOAD_TOO_LARGE, format!("query: {} bytes; at most 1 MiB", text.len())));
    }
    if p.graph_iris.is_empty() && p.sessions.is_empty() && p.ontologies.is_empty() {
        return Err(problem(
            StatusCode::BAD_REQUEST,
            "the dataset is empty: a query sees only the graphs it names. Name a session's map \
             (session=<id> or default-graph-uri=urn:semmap:session:<id>) or an ontology \
             (ontology=<name> or default-graph-uri=urn:semmap:ontology:<name>)",
        ));
    }
    let accept = headers.get(header::ACCEPT).map(|v| v.to_str().unwrap_or(""));
    let Some(formats) = negotiate(accept, false) else {
        return Err(problem(
            StatusCode::NOT_ACCEPTABLE,
            format!("Accept {:?}: none of it is served; this endpoint serves {}", accept.unwrap_or(""), offered(false)),
        ));
    };
    let limits = face.hub.query_limits(p.timeout_ms, p.row_limit);
    let hub = face.hub.clone();
    let deadline = std::time::Instant::now() + limits.timeout;
    run(&face, limits, StatusCode::BAD_REQUEST, move |token| {
        if !p.commit_tokens.is_empty() {
            // The sessions the query reads, by name or by graph IRI.
            let mut named = p.sessions.clone();
            named.extend(
                p.graph_iris
                    .iter()
                    .filter_map(|iri| iri.strip_prefix("urn:semmap:session:"))
                    .map(|key| semmap_app::public_id(key).to_string()),
            );
            hub.await_commits(&who, &named, "commit-token", &p.commit_tokens, deadline)?;
        }
        let graphs = hub.query_graphs_named(&who, &p.sessions, &p.ontologies, "default-graph-uri", &p.graph_iris)?;
        hub.query(&text, &graphs, formats, limits, token)
    })
    .await
}

/// Run blocking query work under admission control and the timeout, as
/// gRPC's `Query` does (the permit stays with the request: at the deadline
/// the request ends and frees its slot, and the worker is cancelled).
async fn run(
    face: &HttpFace,
    limits: Limits,
    missing: StatusCode,
    work: impl FnOnce(CancellationToken) -> Result<QueryOutput, HubError> + Send + 'static,
) -> Result<Response, Response> {
    let _permit = face.admit.clone().try_acquire_owned().map_err(|_| {
        problem(StatusCode::SERVICE_UNAVAILABLE, "server busy: every max_inflight slot is taken; retry with backoff")
    })?;
    let token = CancellationToken::new();
    let cancel = token.clone();
    let worker = tokio::task::spawn_blocking(move || work(token));
    let out = match tokio::time::timeout(limits.timeout, worker).await {
        Ok(Ok(result)) => result.map_err(|e| to_response(e, missing))?,
        Ok(Err(e)) => return Err(problem(StatusCode::INTERNAL_SERVER_ERROR, format!("worker failed: {e}"))),
        Err(_) => {
            cancel.cancel();
            return Err(to_response(HubError::Query(QueryError::Timeout(limits.timeout)), missing));
        }
    };
    let media = if out.media_type.starts_with("text/") {
        format!("{}; charset=utf-8", out.media_type)
    } else {
        out.media_type.to_string()
    };
    let mut r = (StatusCode::OK, out.data).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_str(&media).expect("media types are ASCII"));
    h.insert(header::VARY, HeaderValue::from_static("Accept, Authorization"));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(r)
}

/// `/rdf-graph-store?graph=IRI`: one session's map or one ontology
/// version, whole (bounded by the size limit, not the row limit).
pub async fn graph_store(
    State(face): State<HttpFace>,
    method: Method,
    headers: HeaderMap,
    RawQuery(url_query): RawQuery,
) -> Response {
    match answer_graph(face, method, headers, url_query).await {
        Ok(r) | Err(r) => r,
    }
}

async fn answer_graph(
    face: HttpFace,
    method: Method,
    headers: HeaderMap,
    url_query: Option<String>,
) -> Result<Response, Response> {
    if method != Method::GET && method != Method::HEAD {
        return Err(not_allowed("GET, HEAD", &format!("{method} /rdf-graph-store: the graph store is read-only")));
    }
    let who = caller(&face, &headers)?;
    let pairs = form_pairs(url_query.as_deref().unwrap_or("")).map_err(|e| problem(StatusCode::BAD_REQUEST, e))?;
    let mut graph = None;
    for (k, v) in pairs {
        match k.as_str() {
            "graph" if graph.is_none() => graph = Some(v),
            "graph" => return Err(problem(StatusCode::BAD_REQUEST, "graph: given more than once; name one graph")),
            "default" => {
                return Err(problem(
                    StatusCode::BAD_REQUEST,
                    "default: the default graph is not served; name a graph (graph=urn:semmap:session:<id> \
                     or graph=urn:semmap:ontology:<name>[:v<n>])",
                ));
            }
            _ => {}
        }
    }
    let Some(iri) = graph else {
        return Err(problem(StatusCode::BAD_REQUEST, "graph: missing; name one (graph=urn:semmap:session:<id>)"));
    };
    let accept = headers.get(header::ACCEPT).map(|v| v.to_str().unwrap_or(""));
    let Some(formats) = negotiate(accept, true) else {
        return Err(problem(
            StatusCode::NOT_ACCEPTABLE,
            format!("Accept {:?}: none of it is served; graphs are served as {}", accept.unwrap_or(""), offered(true)),
        ));
    };
    // The whole graph: the size limit bounds it, not the row limit.
    let limits = Limits { rows: usize::MAX, ..face.hub.query_limits(0, 0) };
    let hub = face.hub.clone();
    run(&face, limits, StatusCode::NOT_FOUND, move |token| {
        let graphs = hub.query_graphs_named(&who, &[], &[], "graph", std::slice::from_ref(&iri))?;
        // The dataset is that graph and the vocabulary: every named graph
        // but the vocabulary is the one asked for.
        let text = format!(
            "CONSTRUCT {{ ?s ?p ?o }} WHERE {{ GRAPH ?g {{ ?s ?p ?o }} FILTER(?g != <{}>) }}",
            semmap_store::rdf::VOCABULARY_GRAPH
        );
        hub.query(&text, &graphs, formats, limits, token)
    })
    .await
}
