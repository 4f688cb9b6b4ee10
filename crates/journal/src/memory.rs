//! A step log in memory: the [`StepLog`] contract without a disk, for
//! fuzzing and in-process tests that restart a hub over the same log. It
//! survives nothing but the process; `semmap serve` uses [`crate::Journal`].

use std::collections::BTreeMap;
use std::sync::Mutex;

use crate::{JournalError, Lsn, Recovered, StepLog, lock};

/// One stream: its snapshot (the LSN it covers, its bytes) and the
/// records after it by LSN.
type Stream = (Option<(Lsn, Vec<u8>)>, BTreeMap<Lsn, Vec<u8>>);

#[derive(Default)]
struct Streams {
    next_lsn: Lsn,
    streams: BTreeMap<String, Stream>,
}

/// A step log held in memory (see the module docs).
#[derive(Default)]
pub struct MemoryLog {
    inner: Mutex<Streams>,
}

impl MemoryLog {
    /// An empty log.
    pub fn new() -> MemoryLog {
        MemoryLog::default()
    }
}

impl StepLog for MemoryLog {
    fn append(&self, stream: &str, record: &[u8]) -> Result<Lsn, JournalError> {
        crate::Journal::check_name(stream)?;
        let mut s = lock(&self.inner);
        s.next_lsn += 1;
        let lsn = s.next_lsn;
        s.streams.entry(stream.to_string()).or_default().1.insert(lsn, record.to_vec());
        Ok(lsn)
    }

    fn snapshot(&self, stream: &str, upto: Lsn, state: &[u8]) -> Result<(), JournalError> {
        crate::Journal::check_name(stream)?;
        let mut s = lock(&self.inner);
        let (snapshot, records) = s.streams.entry(stream.to_string()).or_default();
        *snapshot = Some((upto, state.to_vec()));
        *records = records.split_off(&(upto + 1));
        Ok(())
    }

    fn drop_stream(&self, stream: &str) -> Result<(), JournalError> {
        crate::Journal::check_name(stream)?;
        lock(&self.inner).streams.remove(stream);
        Ok(())
    }

    fn heads(&self) -> Result<Vec<Recovered>, JournalError> {
        let s = lock(&self.inner);
        Ok(s.streams
            .iter()
            .map(|(name, (snapshot, _))| Recovered {
                stream: name.clone(),
                snapshot: snapshot.clone(),
                tail: Vec::new(),
            })
            .collect())
    }

    fn tail(&self, stream: &str, after: Lsn) -> Result<Vec<(Lsn, Vec<u8>)>, JournalError> {
        let s = lock(&self.inner);
        Ok(s.streams.get(stream).map_or_else(Vec::new, |(_, records)| {
            records.range(after.saturating_add(1)..).map(|(l, r)| (*l, r.clone())).collect()
        }))
    }

    fn durable_lsn(&self) -> Lsn {
        lock(&self.inner).next_lsn
    }

    fn fault(&self) -> Option<String> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_replace_what_they_cover_and_drops_forget() {
        let log = MemoryLog::new();
        let a1 = log.append("a", b"1").unwrap();
        let a2 = log.append("a", b"2").unwrap();
        log.append("b", b"x").unwrap();
        log.snapshot("a", a1, b"s1").unwrap();
        let r = log.recover().unwrap();
        assert_eq!(r[0].stream, "a");
        assert_eq!(r[0].snapshot, Some((a1, b"s1".to_vec())));
        assert_eq!(r[0].tail, vec![(a2, b"2".to_vec())]);
        log.drop_stream("b").unwrap();
        assert_eq!(log.recover().unwrap().len(), 1);
        assert!(log.append("", b"").is_err(), "an empty name is refused as by the journal");
    }
}
