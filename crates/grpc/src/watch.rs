//! WatchSession's fan-out: the hub tells [`Watchers`] which session
//! changed (its [`semmap_app::ChangeObserver`]); each watched session has a
//! `tokio::sync::watch` channel whose value counts its changes, so a
//! watcher that falls behind sees only that it changed, never a queue.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::watch;

/// The sessions being watched, by session key.
pub struct Watchers {
    channels: Mutex<HashMap<String, watch::Sender<u64>>>,
    /// Watch streams open now, against `max`.
    open: AtomicUsize,
    max: usize,
}

/// One open watch: its channel's receiver, and its place among `max`.
pub struct Watch {
    /// Changes as they come (the value is a change counter).
    pub changes: watch::Receiver<u64>,
    watchers: Arc<Watchers>,
    key: String,
}

impl Drop for Watch {
    /// The last watch of a session takes its channel away, so that with no
    /// stream open the map is empty and [`Watchers::changed`] can return
    /// without taking the lock.
    fn drop(&mut self) {
        let mut channels = self.watchers.channels.lock().unwrap_or_else(|p| p.into_inner());
        // This watch's own receiver is still alive here: 1 means the last.
        if channels.get(&self.key).is_some_and(|tx| tx.receiver_count() <= 1) {
            channels.remove(&self.key);
        }
        self.watchers.open.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Watchers {
    /// At most `max` watch streams open at once.
    pub fn new(max: usize) -> Arc<Watchers> {
        Arc::new(Watchers { channels: Mutex::new(HashMap::new()), open: AtomicUsize::new(0), max })
    }

    /// What the hub calls after each change: nothing when no stream is open
    /// (every step calls this, and most servers have no watcher), else one
    /// map lookup under the lock; a channel nobody receives from any more is
    /// dropped here. A change that races a first subscription may be
    /// skipped, which is harmless: the new watcher starts from the map as it
    /// is.
    pub fn changed(&self, key: &str) {
        if self.open.load(Ordering::Acquire) == 0 {
            return;
        }
        let mut channels = self.channels.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(tx) = channels.get(key) {
            if tx.receiver_count() == 0 {
                channels.remove(key);
            } else {
                tx.send_modify(|n| *n = n.wrapping_add(1));
            }
        }
    }

    /// Start watching the session `key`; `None` when `max` streams are
    /// open already.
    pub fn subscribe(self: &Arc<Self>, key: &str) -> Option<Watch> {
        if self.open.fetch_add(1, Ordering::AcqRel) >= self.max {
            self.open.fetch_sub(1, Ordering::AcqRel);
            return None;
        }
        let mut channels = self.channels.lock().unwrap_or_else(|p| p.into_inner());
        let changes = channels.entry(key.to_string()).or_insert_with(|| watch::channel(0).0).subscribe();
        Some(Watch { changes, watchers: self.clone(), key: key.to_string() })
    }

    /// Sessions with a channel now (watched, or watched until their next
    /// change): for tests.
    pub fn channels(&self) -> usize {
        self.channels.lock().unwrap_or_else(|p| p.into_inner()).len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_reach_the_watchers_of_that_session_only_and_the_cap_holds() {
        let w = Watchers::new(2);
        let mut a = w.subscribe("a").unwrap();
        let b = w.subscribe("b").unwrap();
        assert!(w.subscribe("c").is_none(), "a third stream is over the cap of 2");
        w.changed("a");
        w.changed("a");
        assert!(a.changes.has_changed().unwrap());
        assert_eq!(*a.changes.borrow_and_update(), 2, "two changes, seen as one");
        assert!(!b.changes.has_changed().unwrap());
        drop(b);
        // b was the last watch of its session: its channel went with it.
        assert_eq!(w.channels(), 1);
        w.changed("b");
        assert!(w.subscribe("c").is_some(), "b's slot was given back");
        w.changed("nobody");
        assert!(!a.changes.has_changed().unwrap());
        // Two watches of one session: its channel stays until both are gone.
        let a2 = w.subscribe("a").unwrap();
        drop(a);
        assert_eq!(w.channels(), 1, "a2 still watches");
        w.changed("a");
        assert!(a2.changes.has_changed().unwrap());
        drop(a2);
        assert_eq!(w.channels(), 0, "no stream open, no channel");
        w.changed("a");
    }
}
