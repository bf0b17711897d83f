//! Sliding-window counters per key (an account, a client address), in memory: limits that
//! protect logins and questionnaire submissions in a single-process server.
//!
//! The memory they take is bounded whatever clients send: keys are kept as their SHA-256
//! (an e-mail field of any length costs 32 bytes), a key keeps at most as many events as
//! its limit needs, keys whose events have all expired are dropped, and past
//! [`MAX_KEYS`] the oldest keys make room.

use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use sha2::{Digest, Sha256};

/// More keys than this are not kept: about 10 MB at the limits the service uses.
pub const MAX_KEYS: usize = 50_000;

type Key = [u8; 32];

fn key_of(key: &str) -> Key {
    Sha256::digest(key.as_bytes()).into()
}

pub struct SlidingWindow {
    window: Duration,
    events: Mutex<HashMap<Key, VecDeque<Instant>>>,
}

impl SlidingWindow {
    pub fn new(window: Duration) -> Self {
        SlidingWindow {
            window,
            events: Mutex::new(HashMap::new()),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<Key, VecDeque<Instant>>> {
        self.events.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// `Err(wait)` when `times` already holds `max` events in the window.
    fn full(
        &self,
        times: Option<&mut VecDeque<Instant>>,
        max: u32,
        now: Instant,
    ) -> Result<(), Duration> {
        let Some(times) = times else {
            return Ok(());
        };
        while times
            .front()
            .is_some_and(|t| now.duration_since(*t) > self.window)
        {
            times.pop_front();
        }
        match times.front() {
            Some(oldest) if times.len() as u32 >= max => {
                Err(self.window.saturating_sub(now.duration_since(*oldest)))
            }
            _ => Ok(()),
        }
    }

    /// Checks every `(key, max)` and, only when all allow it, counts one event for each, in
    /// one step: parallel requests cannot all pass a check made before any is counted.
    pub fn hit_all(&self, keys: &[(&str, u32)]) -> Result<(), Duration> {
        let now = Instant::now();
        let mut events = self.lock();
        for (key, max) in keys {
            self.full(events.get_mut(&key_of(key)), *max, now)?;
        }
        if events.len() + keys.len() > MAX_KEYS {
            self.make_room(&mut events, now);
        }
        for (key, max) in keys {
            let times = events.entry(key_of(key)).or_default();
            times.push_back(now);
            // Only the latest `max` events can decide a later check.
            while times.len() > *max as usize {
                times.pop_front();
            }
        }
        Ok(())
    }

    /// Checks and, when allowed, counts the event.
    pub fn hit(&self, key: &str, max: u32) -> Result<(), Duration> {
        self.hit_all(&[(key, max)])
    }

    /// Takes back the latest event of `key` (a counted attempt that turned out not to be one).
    pub fn forget_latest(&self, key: &str) {
        let mut events = self.lock();
        let k = key_of(key);
        if let Some(times) = events.get_mut(&k) {
            times.pop_back();
            if times.is_empty() {
                events.remove(&k);
            }
        }
    }

    pub fn clear(&self, key: &str) {
        self.lock().remove(&key_of(key));
    }

    /// Drops the keys whose events have expired, then, if still too many, those whose
    /// latest event is oldest.
    fn make_room(&self, events: &mut HashMap<Key, VecDeque<Instant>>, now: Instant) {
        events.retain(|_, times| {
            times
                .back()
                .is_some_and(|t| now.duration_since(*t) <= self.window)
        });
        if events.len() >= MAX_KEYS {
            let mut latest: Vec<Instant> =
                events.values().filter_map(|t| t.back().copied()).collect();
            latest.sort_unstable();
            let cut = latest[latest.len() - MAX_KEYS / 2];
            events.retain(|_, times| times.back().is_some_and(|t| *t >= cut));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_is_held_back_once_it_has_its_events_and_others_are_not() {
        let w = SlidingWindow::new(Duration::from_secs(60));
        assert!(w.hit("a", 2).is_ok() && w.hit("a", 2).is_ok());
        let wait = w.hit("a", 2).unwrap_err();
        assert!(wait > Duration::from_secs(59));
        assert!(w.hit("b", 2).is_ok());
        w.clear("a");
        assert!(w.hit("a", 2).is_ok());
    }

    #[test]
    fn several_keys_are_counted_together_or_not_at_all() {
        let w = SlidingWindow::new(Duration::from_secs(60));
        assert!(w.hit_all(&[("account", 5), ("address", 1)]).is_ok());
        assert!(w.hit_all(&[("other account", 5), ("address", 1)]).is_err());
        assert!(
            w.hit("other account", 1).is_ok(),
            "the refused attempt counted for neither key"
        );
        w.forget_latest("address");
        assert!(w.hit("address", 1).is_ok());
    }

    #[test]
    fn memory_stays_bounded_however_many_keys_come() {
        let w = SlidingWindow::new(Duration::from_secs(60));
        for i in 0..MAX_KEYS * 2 {
            let long = format!("{i}{}", "x".repeat(1000));
            let _ = w.hit(&long, 5);
        }
        let kept = w.lock().len();
        assert!(kept <= MAX_KEYS, "{kept} keys kept");
        for _ in 0..100 {
            let _ = w.hit("one", 1000);
        }
        assert!(w.lock()[&key_of("one")].len() <= 1000);
    }
}
