//! Thin handlers: validate, convert, call the hub on a blocking thread,
//! convert back.

use std::pin::Pin;
use std::sync::Arc;

use tokio_stream::Stream;
use tokio_util::sync::CancellationToken as Shutdown;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{self, class};
use super::pb;
use super::status::{invalid, to_status};
use super::watch::Watchers;
use semmap_app::{Caller, Hub, HubError, SessionSpec, Step, StepDone};
use semmap_core::mapping::PlaceId;

/// The caller `auth::Authenticated` attached (local use: [`Caller::local`]).
fn caller<T>(req: &Request<T>) -> Caller {
    req.extensions().get::<Caller>().cloned().unwrap_or_else(Caller::local)
}

/// Admission control: at most this many calls do blocking work at once;
/// the next is shed with RESOURCE_EXHAUSTED instead of queueing.
pub type Admission = Arc<tokio::sync::Semaphore>;

fn admit(admission: &Admission) -> Result<tokio::sync::OwnedSemaphorePermit, Status> {
    admission.clone().try_acquire_owned().map_err(|_| {
        // The semaphore knows no total, and the number free is 0 by
        // definition here: name the setting, not a count.
        Status::resource_exhausted("server busy: every max_inflight slot is taken; retry with backoff")
    })
}

/// Run blocking hub work off the async threads, if admitted.
async fn blocking<T: Send + 'static>(
    hub: &Arc<Hub>,
    admission: &Admission,
    f: impl FnOnce(&Hub) -> Result<T, HubError> + Send + 'static,
) -> Result<T, Status> {
    let permit = admit(admission)?;
    let hub = hub.clone();
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        f(&hub)
    })
    .await
    .map_err(|e| Status::internal(format!("worker failed: {e}")))?
    .map_err(to_status)
}

/// OntologyService.
pub struct OntologyApi {
    /// The hub.
    pub hub: Arc<Hub>,
    /// Shared admission control.
    pub admit: Admission,
}

#[tonic::async_trait]
impl pb::ontology_service_server::OntologyService for OntologyApi {
    async fn load_ontology(
        &self,
        req: Request<pb::LoadOntologyRequest>,
    ) -> Result<Response<pb::LoadOntologyResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let format = convert::rdf_format(r.format, &r.file_name)?;
        let options = semmap_app::LoadOptions {
            graphs: r.graphs,
            reasoning: convert::reasoning(r.reasoning)?,
            preferred_namespaces: r.preferred_namespaces,
        };
        let s = blocking(&self.hub, &self.admit, move |h| {
            h.load_ontology_with(&who, &r.name, &r.content, format, &options)
        })
        .await?;
        Ok(Response::new(pb::LoadOntologyResponse { ontology: Some((&s).into()), unchanged: s.unchanged }))
    }

    async fn list_ontologies(
        &self,
        req: Request<pb::ListOntologiesRequest>,
    ) -> Result<Response<pb::ListOntologiesResponse>, Status> {
        let who = caller(&req);
        let list = blocking(&self.hub, &self.admit, move |h| Ok(h.list_ontologies(&who))).await?;
        Ok(Response::new(pb::ListOntologiesResponse { ontologies: list.iter().map(Into::into).collect() }))
    }

    async fn get_ontology(
        &self,
        req: Request<pb::GetOntologyRequest>,
    ) -> Result<Response<pb::GetOntologyResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let s = blocking(&self.hub, &self.admit, move |h| h.get_ontology(&who, &r.name, r.version)).await?;
        Ok(Response::new(pb::GetOntologyResponse { ontology: Some((&s).into()) }))
    }

    async fn delete_ontology(
        &self,
        req: Request<pb::DeleteOntologyRequest>,
    ) -> Result<Response<pb::DeleteOntologyResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let n = blocking(&self.hub, &self.admit, move |h| h.delete_ontology(&who, &r.name)).await?;
        Ok(Response::new(pb::DeleteOntologyResponse { versions_deleted: n as u32 }))
    }

    async fn resolve_label(
        &self,
        req: Request<pb::ResolveLabelRequest>,
    ) -> Result<Response<pb::ResolveLabelResponse>, Status> {
        let r = req.into_inner();
        let lang = r.language.clone();
        let (o, resolved) =
            blocking(&self.hub, &self.admit, move |h| h.resolve(&r.ontology, &r.label, &r.language)).await?;
        Ok(Response::new(pb::ResolveLabelResponse {
            classes: resolved.classes.iter().map(|&c| class(&o, c, &lang)).collect(),
            ambiguous: resolved.ambiguous.len() as u32,
        }))
    }

    async fn relate(&self, req: Request<pb::RelateRequest>) -> Result<Response<pb::RelateResponse>, Status> {
        let r = req.into_inner();
        let lang = r.language.clone();
        let r = blocking(&self.hub, &self.admit, move |h| h.relate(&r.ontology, &r.a, &r.b, &r.language)).await?;
        Ok(Response::new(pb::RelateResponse {
            a: Some(class(&r.ontology, r.a, &lang)),
            b: Some(class(&r.ontology, r.b, &lang)),
            relation: Some(r.relation.into()),
            likelihood: r.likelihood,
        }))
    }

    async fn likelihood(
        &self,
        req: Request<pb::LikelihoodRequest>,
    ) -> Result<Response<pb::LikelihoodResponse>, Status> {
        let r = req.into_inner();
        let lang = r.language.clone();
        let f = blocking(&self.hub, &self.admit, move |h| h.likelihood(&r.ontology, &r.observed, &r.seen, &r.language))
            .await?;
        let (matched, relation, likelihood) = match f.best {
            Some(b) => (Some(class(&f.ontology, b.class, &lang)), Some(b.relation.into()), b.likelihood),
            None => (None, None, 0.0),
        };
        Ok(Response::new(pb::LikelihoodResponse { likelihood, matched, relation, per_class: f.each }))
    }
}

/// SessionService.
pub struct SessionApi {
    /// The hub.
    pub hub: Arc<Hub>,
    /// Shared admission control.
    pub admit: Admission,
    /// Cancelled when the server shuts down: open Walk streams end.
    pub shutdown: Shutdown,
    /// The largest response, bytes of the encoded (uncompressed) message:
    /// one limit whatever the compression, checked here before sending.
    pub max_response_bytes: usize,
    /// WatchSession's fan-out (the hub's change observer feeds it).
    pub watchers: Arc<Watchers>,
}

/// Refuse a response larger than `max` bytes encoded, naming its size.
fn bounded<M: prost::Message>(what: &str, msg: M, max: usize) -> Result<Response<M>, Status> {
    let len = msg.encoded_len();
    if len > max {
        return Err(Status::resource_exhausted(format!(
            "{what} response would be {len} bytes, above the server's max_message_bytes of {max}; \
             ask for less (ExportMap, Query with LIMIT)"
        )));
    }
    Ok(Response::new(msg))
}

type WalkStream = Pin<Box<dyn Stream<Item = Result<pb::WalkResponse, Status>> + Send>>;
type WatchStream = Pin<Box<dyn Stream<Item = Result<pb::WatchSessionResponse, Status>> + Send>>;

#[tonic::async_trait]
impl pb::session_service_server::SessionService for SessionApi {
    async fn create_session(
        &self,
        req: Request<pb::CreateSessionRequest>,
    ) -> Result<Response<pb::CreateSessionResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let params = convert::engine_params(r.params)?;
        let origin = convert::geo_origin(r.origin);
        let s = blocking(&self.hub, &self.admit, move |h| {
            let spec = SessionSpec { ontology: &r.ontology, params, id: &r.session_id, language: &r.language, origin };
            h.create_session(&who, spec)
        })
        .await?;
        Ok(Response::new(pb::CreateSessionResponse { session: Some((&s).into()) }))
    }

    async fn get_session(
        &self,
        req: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::GetSessionResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let s = blocking(&self.hub, &self.admit, move |h| h.get_session(&who, &r.session_id)).await?;
        Ok(Response::new(pb::GetSessionResponse { session: Some((&s).into()) }))
    }

    async fn list_sessions(
        &self,
        req: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let size = match r.page_size {
            0 => 100,
            n @ 1..=1000 => n as usize,
            n => return Err(invalid("page_size", format!("{n} is not in 1..=1000"))),
        };
        let (items, next) =
            blocking(&self.hub, &self.admit, move |h| h.list_sessions(&who, &r.page_token, size)).await?;
        Ok(Response::new(pb::ListSessionsResponse {
            sessions: items.iter().map(Into::into).collect(),
            next_page_token: next.unwrap_or_default(),
        }))
    }

    async fn delete_session(
        &self,
        req: Request<pb::DeleteSessionRequest>,
    ) -> Result<Response<pb::DeleteSessionResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        blocking(&self.hub, &self.admit, move |h| h.delete_session(&who, &r.session_id)).await?;
        Ok(Response::new(pb::DeleteSessionResponse {}))
    }

    async fn migrate_session(
        &self,
        req: Request<pb::MigrateSessionRequest>,
    ) -> Result<Response<pb::MigrateSessionResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let (s, previous_version) =
            blocking(&self.hub, &self.admit, move |h| h.migrate_session(&who, &r.session_id, r.ontology_version))
                .await?;
        Ok(Response::new(pb::MigrateSessionResponse { session: Some((&s).into()), previous_version }))
    }

    async fn localize(&self, req: Request<pb::LocalizeRequest>) -> Result<Response<pb::LocalizeResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let odometry = convert::odometry(r.odometry)?;
        let _permit = admit(&self.admit)?;
        // The step's own work runs here; its wait for the step log is this
        // future's, not a thread's (a thread hop and a parked thread per
        // step cost more CPU than the step).
        let (tx, rx) = tokio::sync::oneshot::channel();
        let done: StepDone = Box::new(move |result| {
            let _ = tx.send(result);
        });
        let step = Step {
            caller: &who,
            id: &r.session_id,
            expected_instance: None,
            odometry: odometry.clone(),
            labels: &r.labels,
        };
        if let Err(done) = self.hub.try_localize_then(step, done) {
            // The session must be replayed (or read from a shared log)
            // first, or another step of it is waiting for the log: the
            // waiting way, off the async threads.
            let (hub, who, id, odometry, labels) =
                (self.hub.clone(), who.clone(), r.session_id.clone(), odometry.clone(), r.labels.clone());
            tokio::task::spawn_blocking(move || done(hub.localize(&who, &id, odometry, &labels)));
        }
        let result = rx.await.map_err(|_| Status::internal("the step was dropped unanswered"))?;
        let result = match result {
            // Fenced on a shared log (another localizer stepped the session
            // first): nothing was taken; the waiting way reads the session
            // again and takes the step after the other's.
            Err(e) if e.code() == semmap_app::ErrorCode::Aborted => {
                let hub = self.hub.clone();
                tokio::task::spawn_blocking(move || hub.localize(&who, &r.session_id, odometry, &r.labels))
                    .await
                    .map_err(|e| Status::internal(format!("the step's thread failed: {e}")))?
            }
            other => other,
        };
        let report = result.map_err(to_status)?;
        Ok(Response::new((&report).into()))
    }

    type WalkStream = WalkStream;

    async fn walk(&self, req: Request<Streaming<pb::WalkRequest>>) -> Result<Response<WalkStream>, Status> {
        let who = caller(&req);
        let mut inbound = req.into_inner();
        let hub = self.hub.clone();
        let admit = self.admit.clone();
        let shutdown = self.shutdown.clone();
        let (tx, rx) = tokio::sync::mpsc::channel(16);
        tokio::spawn(async move {
            // The stream is bound to the session instance of its first step:
            // one deleted and re-created under the same id is another.
            let mut session: Option<(String, u64)> = None;
            loop {
                let msg = tokio::select! {
                    _ = shutdown.cancelled() => break,
                    m = inbound.message() => m,
                };
                let r = match msg {
                    Ok(Some(r)) => r,
                    Ok(None) => break,
                    Err(e) => {
                        let _ = tx.send(Err(e)).await;
                        break;
                    }
                };
                if let Some((id, _)) = &session
                    && *id != r.session_id
                {
                    let _ = tx
                        .send(Err(invalid(
                            "session_id",
                            format!("{:?} differs from this stream's {id:?}", r.session_id),
                        )))
                        .await;
                    break;
                }
                let expected = session.as_ref().map(|s| s.1);
                let id = r.session_id.clone();
                let result = match convert::odometry(r.odometry) {
                    Ok(odometry) => {
                        let who = who.clone();
                        blocking(&hub, &admit, move |h| {
                            h.localize_instance(&who, &r.session_id, expected, odometry, &r.labels)
                        })
                        .await
                        .map(|rep| {
                            session = Some((id, rep.instance));
                            pb::WalkResponse { step: Some((&rep).into()), error: None }
                        })
                    }
                    Err(e) => Err(e),
                };
                // A refused step is answered in the stream, which goes on: a
                // typo must not end a phone's walk (the step changed nothing).
                let response = result.unwrap_or_else(|status| pb::WalkResponse {
                    step: None,
                    error: Some(pb::StepError { code: status.code() as i32, message: status.message().to_string() }),
                });
                if tx.send(Ok(response)).await.is_err() {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(tokio_stream::wrappers::ReceiverStream::new(rx))))
    }

    type WatchSessionStream = WatchStream;

    async fn watch_session(&self, req: Request<pb::WatchSessionRequest>) -> Result<Response<WatchStream>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let every = match r.min_interval_ms {
            0 => std::time::Duration::from_millis(100),
            n @ 1..=60_000 => std::time::Duration::from_millis(n.into()),
            n => return Err(invalid("min_interval_ms", format!("{n} is not in 0..=60000"))),
        };
        let key = who.session_key(&r.session_id).map_err(to_status)?;
        // Subscribed before the first map is read, so no step falls between.
        let mut watch = self.watchers.subscribe(&key).ok_or_else(|| {
            Status::resource_exhausted("every WatchSession slot of this server is taken; retry later")
        })?;
        let (hub, admit, max) = (self.hub.clone(), self.admit.clone(), self.max_response_bytes);
        let (id, shutdown) = (r.session_id, self.shutdown.clone());
        let map_now = move || {
            let (who, id) = (who.clone(), id.clone());
            let (hub, admit) = (hub.clone(), admit.clone());
            async move {
                let m = blocking(&hub, &admit, move |h| h.get_map(&who, &id)).await?;
                let msg = pb::WatchSessionResponse { map: Some(pb::GetMapResponse::from(&m)) };
                bounded("WatchSession", msg, max).map(Response::into_inner)
            }
        };
        let first = map_now().await?;
        let (tx, rx) = tokio::sync::mpsc::channel(2);
        tokio::spawn(async move {
            let mut sent_steps = first.map.as_ref().map(|m| m.steps);
            if tx.send(Ok(first)).await.is_err() {
                return;
            }
            loop {
                tokio::select! {
                    _ = shutdown.cancelled() => return,
                    _ = tx.closed() => return,
                    changed = watch.changes.changed() => if changed.is_err() { return },
                }
                // Coalesce: whatever else changes during the pause is in the
                // one map read after it.
                tokio::select! {
                    _ = shutdown.cancelled() => return,
                    _ = tokio::time::sleep(every) => {}
                }
                watch.changes.borrow_and_update();
                let next = match map_now().await {
                    // Busy is not the end of a watch: try again next change.
                    Err(s) if s.code() == tonic::Code::ResourceExhausted && s.message().starts_with("server busy") => {
                        continue;
                    }
                    other => other,
                };
                let end = next.is_err();
                if let Ok(m) = &next {
                    let steps = m.map.as_ref().map(|m| m.steps);
                    if steps == sent_steps {
                        continue;
                    }
                    sent_steps = steps;
                }
                if tx.send(next).await.is_err() || end {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(tokio_stream::wrappers::ReceiverStream::new(rx))))
    }

    async fn get_map(&self, req: Request<pb::GetMapRequest>) -> Result<Response<pb::GetMapResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let m = blocking(&self.hub, &self.admit, move |h| h.get_map(&who, &r.session_id)).await?;
        bounded("GetMap", pb::GetMapResponse::from(&m), self.max_response_bytes)
    }

    async fn export_map(&self, req: Request<pb::ExportMapRequest>) -> Result<Response<pb::ExportMapResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let format = convert::map_format(r.format)?;
        let (content, media) =
            blocking(&self.hub, &self.admit, move |h| h.export_map(&who, &r.session_id, format)).await?;
        bounded("ExportMap", pb::ExportMapResponse { content, media_type: media.to_string() }, self.max_response_bytes)
    }

    async fn import_map(&self, req: Request<pb::ImportMapRequest>) -> Result<Response<pb::ImportMapResponse>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        let format = convert::map_format(r.format)?;
        let create = r.session.ok_or_else(|| invalid("session", "is required (ontology, params, id)"))?;
        let params = convert::engine_params(create.params)?;
        let origin = convert::geo_origin(create.origin);
        let start = (r.start_place_id != 0).then_some(PlaceId(r.start_place_id));
        let s = blocking(&self.hub, &self.admit, move |h| {
            let spec = SessionSpec {
                ontology: &create.ontology,
                params,
                id: &create.session_id,
                language: &create.language,
                origin,
            };
            h.import_map(&who, &r.content, format, spec, start)
        })
        .await?;
        Ok(Response::new(pb::ImportMapResponse { session: Some((&s).into()) }))
    }
}

/// QueryService.
pub struct QueryApi {
    /// The hub.
    pub hub: Arc<Hub>,
    /// Shared admission control.
    pub admit: Admission,
}

type QueryStream = Pin<Box<dyn Stream<Item = Result<pb::QueryResponse, Status>> + Send>>;

/// Cancels a query when the call is dropped (client gone) or times out.
struct CancelOnDrop(semmap_store::query::CancellationToken);
impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

/// Result chunks are at most this large.
pub const CHUNK_BYTES: usize = 64 * 1024;

#[tonic::async_trait]
impl pb::query_service_server::QueryService for QueryApi {
    type QueryStream = QueryStream;

    async fn query(&self, req: Request<pb::QueryRequest>) -> Result<Response<QueryStream>, Status> {
        let who = caller(&req);
        let r = req.into_inner();
        if r.query.len() > 1 << 20 {
            return Err(invalid("query", format!("is {} bytes; at most 1 MiB", r.query.len())));
        }
        let format = convert::result_format(r.format)?;
        let limits = self.hub.query_limits(r.timeout_ms, r.row_limit);
        let timeout = limits.timeout;
        let token = semmap_store::query::CancellationToken::new();
        let guard = CancelOnDrop(token.clone());
        let hub = self.hub.clone();
        // The permit stays with this call, not with the worker: at the
        // deadline the call ends and frees its slot, even if the worker
        // needs a moment more to notice the cancellation.
        let _permit = admit(&self.admit)?;
        let deadline = std::time::Instant::now() + timeout;
        let work = tokio::task::spawn_blocking(move || {
            hub.await_commits(&who, &r.sessions, "commit_tokens", &r.commit_tokens, deadline)?;
            let graphs = hub.query_graphs(&who, &r.sessions, &r.ontologies)?;
            hub.query(&r.query, &graphs, format, limits, token)
        });
        let out = match tokio::time::timeout(timeout, work).await {
            Ok(joined) => joined.map_err(|e| Status::internal(format!("worker failed: {e}")))?.map_err(to_status)?,
            Err(_) => {
                drop(guard);
                return Err(to_status(HubError::Query(semmap_store::query::QueryError::Timeout(timeout))));
            }
        };
        drop(guard);
        let media = out.media_type.to_string();
        let total = out.rows;
        let chunks: Vec<Vec<u8>> = if out.data.is_empty() {
            vec![Vec::new()]
        } else {
            out.data.chunks(CHUNK_BYTES).map(<[u8]>::to_vec).collect()
        };
        let n = chunks.len();
        let stream = tokio_stream::iter(chunks.into_iter().enumerate().map(move |(i, data)| {
            Ok(pb::QueryResponse {
                data,
                media_type: media.clone(),
                row_count: if i + 1 == n { total } else { 0 },
                last: i + 1 == n,
            })
        }));
        Ok(Response::new(Box::pin(stream)))
    }
}
