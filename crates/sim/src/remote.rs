//! The simulator's mapper over the gRPC API (`semmap simulate --server
//! URL`): each mapped episode is a session on a running server, each step
//! a Localize call, so the paper's experiment measures the service itself.
//! The server runs the same engine, and doubles cross protobuf unchanged,
//! so for the same parameters the numbers equal the in-process run's.

use std::sync::atomic::{AtomicU64, Ordering};

use tonic::metadata::MetadataValue;
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

use crate::{Mapper, MapperError, MapperFactory, MapperStep};
use semmap_core::mapping::{EngineParams, Leg};
use semmap_grpc::about_session;
use semmap_grpc::pb;
use semmap_grpc::pb::ontology_service_client::OntologyServiceClient;
use semmap_grpc::pb::session_service_client::SessionServiceClient;
use semmap_ontology::Ontology;

/// Adds `authorization: Bearer TOKEN` when a token is set.
#[derive(Clone)]
pub struct Bearer(Option<MetadataValue<tonic::metadata::Ascii>>);

impl Interceptor for Bearer {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert("authorization", v.clone());
        }
        Ok(req)
    }
}

type Sessions = SessionServiceClient<InterceptedService<Channel, Bearer>>;

fn remote(e: impl std::fmt::Display) -> MapperError {
    MapperError::Remote(e.to_string())
}

fn status(what: &str, s: tonic::Status) -> MapperError {
    MapperError::Remote(format!("{what}: {:?}: {}", s.code(), s.message()))
}

/// Connects once and makes one [`RemoteMapper`] (one session) per episode.
pub struct RemoteFactory {
    runtime: tokio::runtime::Runtime,
    channel: Channel,
    bearer: Bearer,
    ontology: String,
    prefix: String,
    next: AtomicU64,
}

impl RemoteFactory {
    /// Connect to `url` (`http://` or `https://`), check that the server's
    /// ontology `ontology` is the graph the simulator uses (`local_hash`, its
    /// canonical hash: the same triples in any syntax or order), and name
    /// sessions `sim-<pid>-<n>`.
    pub fn connect(
        url: &str,
        token: Option<&str>,
        ontology: &str,
        local_hash: &str,
    ) -> Result<RemoteFactory, MapperError> {
        let runtime =
            tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(remote)?;
        let bearer = Bearer(
            token
                .map(|t| MetadataValue::try_from(format!("Bearer {t}")))
                .transpose()
                .map_err(|_| MapperError::Remote("the token is not valid in a header".into()))?,
        );
        let channel = runtime.block_on(async {
            let endpoint = Channel::from_shared(url.to_string()).map_err(remote)?;
            endpoint.connect().await.map_err(|e| MapperError::Remote(format!("connecting to {url}: {e}")))
        })?;
        let mut onto = OntologyServiceClient::with_interceptor(channel.clone(), bearer.clone());
        let info = runtime
            .block_on(onto.get_ontology(pb::GetOntologyRequest { name: ontology.into(), version: 0 }))
            .map_err(|s| status(&format!("ontology {ontology:?} on the server"), s))?
            .into_inner()
            .ontology
            .ok_or_else(|| MapperError::Remote("GetOntology answered no ontology".into()))?;
        if info.content_hash != local_hash {
            return Err(MapperError::Remote(format!(
                "the server's ontology {ontology:?} (version {}, canonical SHA-256 {}) is not the simulator's \
                 (canonical SHA-256 {local_hash}); load the same graph on the server, without reasoning",
                info.version, info.content_hash
            )));
        }
        Ok(RemoteFactory {
            runtime,
            channel,
            bearer,
            ontology: ontology.to_string(),
            prefix: format!("sim-{}", std::process::id()),
            next: AtomicU64::new(0),
        })
    }
}

impl MapperFactory for RemoteFactory {
    fn make<'o>(
        &'o self,
        _ontology: &'o Ontology,
        params: EngineParams,
        lang: &str,
    ) -> Result<Box<dyn Mapper + 'o>, MapperError> {
        Ok(Box::new(RemoteMapper {
            factory: self,
            client: SessionServiceClient::with_interceptor(self.channel.clone(), self.bearer.clone()),
            params: pb::EngineParams::from(&params),
            lang: lang.to_string(),
            session: None,
        }))
    }
}

/// One episode's session on the server.
pub struct RemoteMapper<'f> {
    factory: &'f RemoteFactory,
    client: Sessions,
    params: pb::EngineParams,
    lang: String,
    session: Option<String>,
}

impl RemoteMapper<'_> {
    fn block<T>(&self, f: impl std::future::Future<Output = T>) -> T {
        self.factory.runtime.block_on(f)
    }

    fn delete(&mut self) {
        if let Some(id) = self.session.take() {
            let mut c = self.client.clone();
            // Best effort: a session left behind is only litter.
            let _ =
                self.block(c.delete_session(about_session(&id, pb::DeleteSessionRequest { session_id: id.clone() })));
        }
    }
}

impl Mapper for RemoteMapper<'_> {
    fn reset(&mut self) -> Result<(), MapperError> {
        self.delete();
        let n = self.factory.next.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}-{n}", self.factory.prefix);
        let req = pb::CreateSessionRequest {
            ontology: self.factory.ontology.clone(),
            params: Some(self.params),
            session_id: id.clone(),
            language: self.lang.clone(),
            origin: None,
        };
        let mut c = self.client.clone();
        self.block(c.create_session(about_session(&id, req))).map_err(|s| status("CreateSession", s))?;
        self.session = Some(id);
        Ok(())
    }

    fn step(&mut self, legs: &[Leg], words: &[String]) -> Result<MapperStep, MapperError> {
        let id = self.session.clone().ok_or_else(|| MapperError::Remote("step before reset".into()))?;
        let legs = legs
            .iter()
            .map(|l| pb::Leg {
                heading_rad: l.heading_rad,
                distance_m: l.distance_m,
                heading_sd_rad: l.heading_sd_rad,
                distance_sd_m: l.distance_sd_m,
            })
            .collect();
        let req = pb::LocalizeRequest {
            session_id: id.clone(),
            odometry: Some(pb::Odometry { motion: Some(pb::odometry::Motion::Legs(pb::Legs { legs })) }),
            labels: words.to_vec(),
        };
        let mut c = self.client.clone();
        let r = self.block(c.localize(about_session(&id, req))).map_err(|s| status("Localize", s))?.into_inner();
        let p = r.position.unwrap_or_default();
        Ok(MapperStep { node: r.place_id, created: r.created, position_m: [p.x_m, p.y_m] })
    }

    fn nodes(&self) -> Result<Vec<(u64, [f64; 2])>, MapperError> {
        let Some(id) = self.session.clone() else { return Ok(Vec::new()) };
        let mut c = self.client.clone();
        let m = self
            .block(c.get_map(about_session(&id, pb::GetMapRequest { session_id: id.clone() })))
            .map_err(|s| status("GetMap", s))?;
        Ok(m.into_inner()
            .places
            .iter()
            .map(|p| {
                let q = p.position.unwrap_or_default();
                (p.id, [q.x_m, q.y_m])
            })
            .collect())
    }
}

impl Drop for RemoteMapper<'_> {
    fn drop(&mut self) {
        self.delete();
    }
}
