//! The hub's use of the step log ([`semmap_journal::StepLog`]): one stream
//! per session, named by the session's key; its snapshot is the session's
//! metadata and whole state, its records are the steps since, each a
//! [`StepRecord`]; both JSON (doubles round-trip bit for bit). Restoring a
//! session is its snapshot plus the replay of its records, each checked to
//! decide what it decided when it was taken.

use semmap_core::mapping::{EngineParams, MapState, StateSnapshot, StepRecord, localize};
use semmap_journal::Recovered;
use semmap_store::rdf::SessionMeta;
use serde::{Deserialize, Serialize};

use std::sync::Arc;

use crate::{LoadedOntology, Session};

/// A stream that is no session's (session keys have no `@`): its presence
/// says the log holds every session, so a session graph in the store
/// without a stream is one whose delete was interrupted. Before it exists
/// (a store from before the step log) the sessions are read from their
/// graphs once and written into the log.
pub(crate) const ADOPTED_STREAM: &str = "@semmap-step-log";

#[derive(Serialize, Deserialize)]
struct SessionSnapshot {
    meta: SessionMeta,
    state: StateSnapshot,
}

/// A session's snapshot, as the log keeps it.
pub(crate) fn snapshot_bytes(meta: &SessionMeta, state: &StateSnapshot) -> Vec<u8> {
    #[derive(Serialize)]
    struct Borrowed<'a> {
        meta: &'a SessionMeta,
        state: &'a StateSnapshot,
    }
    serde_json::to_vec(&Borrowed { meta, state }).expect("a snapshot serialises")
}

/// A step, as the log keeps it.
pub(crate) fn step_bytes(record: &StepRecord) -> Vec<u8> {
    serde_json::to_vec(record).expect("a step record serialises")
}

/// A stream's snapshot read as `T` (the whole snapshot, or its metadata
/// only), checked to name the stream's session and valid parameters.
fn parse_snapshot<T: serde::de::DeserializeOwned>(
    r: &Recovered,
    meta: impl Fn(&T) -> &SessionMeta,
) -> Result<(u64, T), String> {
    let (upto, bytes) = r.snapshot.as_ref().ok_or("its step log has records but no snapshot")?;
    let snap: T =
        serde_json::from_slice(bytes).map_err(|e| format!("its snapshot in the step log is unreadable: {e}"))?;
    let m = meta(&snap);
    if m.id != r.stream {
        return Err(format!("its snapshot names session {:?}", m.id));
    }
    m.params.validate().map_err(|e| format!("stored engine parameters are invalid: {e}"))?;
    Ok((*upto, snap))
}

/// A session's metadata from its stream's snapshot, without its state
/// (what start-up needs to register the session before it is replayed).
pub(crate) fn snapshot_meta(r: &Recovered) -> Result<SessionMeta, String> {
    #[derive(Deserialize)]
    struct MetaOnly {
        meta: SessionMeta,
    }
    Ok(parse_snapshot(r, |m: &MetaOnly| &m.meta)?.1.meta)
}

/// A session from its stream, on `ontology` (the version its snapshot
/// names): the snapshot, then every record replayed. The error says why it
/// cannot be restored (the session is quarantined).
pub(crate) fn restore(ontology: Arc<LoadedOntology>, r: &Recovered) -> Result<Session, String> {
    let (upto, snap) = parse_snapshot(r, |s: &SessionSnapshot| &s.meta)?;
    let mut state = MapState::try_from(snap.state).map_err(|e| format!("its snapshot is invalid: {e}"))?;
    // Replayed in place (no copy per step): on any error the session is
    // quarantined, not used.
    let lsn = replay(&snap.meta.params, &ontology, &mut state, &r.tail)?.unwrap_or(upto);
    let mut session = Session::new(snap.meta, ontology, state);
    session.lsn = lsn;
    session.tail = r.tail.len() as u64;
    Ok(session)
}

/// Replay `tail` (a stream's records, in order) onto `state`: each record
/// must be the state's next step and decide, replayed, what it decided
/// when it was taken. The LSN of the last record (`None` for no record).
/// On an error `state` holds the steps before the failing one.
pub(crate) fn replay(
    params: &EngineParams,
    ontology: &LoadedOntology,
    state: &mut MapState,
    tail: &[(u64, Vec<u8>)],
) -> Result<Option<u64>, String> {
    let relations = ontology.ontology.relations();
    let mut lsn = None;
    for (at, bytes) in tail {
        let record: StepRecord =
            serde_json::from_slice(bytes).map_err(|e| format!("step log record {at} is unreadable: {e}"))?;
        if record.step != state.steps + 1 {
            return Err(format!("step log record {at} is step {}, after step {}", record.step, state.steps));
        }
        let outcome = localize(params, relations, state, &record.input)
            .map_err(|e| format!("replaying step {}: {e}", record.step))?;
        if outcome.place != record.place || outcome.created != record.created {
            return Err(format!(
                "replaying step {} ended at place {} (created: {}), the log says {} (created: {})",
                record.step, outcome.place, outcome.created, record.place, record.created
            ));
        }
        lsn = Some(*at);
    }
    Ok(lsn)
}
