//! Sliding-window counters per key (an account, a client address), in memory: limits that
//! protect logins and questionnaire submissions in a single-process server.

use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub struct SlidingWindow {
    window: Duration,
    events: Mutex<HashMap<String, VecDeque<Instant>>>,
}

impl SlidingWindow {
    pub fn new(window: Duration) -> Self {
        SlidingWindow {
            window,
            events: Mutex::new(HashMap::new()),
        }
    }

    /// `Err(wait)` when `key` already has `max` events in the window.
    pub fn check(&self, key: &str, max: u32) -> Result<(), Duration> {
        let now = Instant::now();
        let mut events = self.events.lock().unwrap_or_else(|p| p.into_inner());
        let Some(times) = events.get_mut(key) else {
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

    pub fn record(&self, key: &str) {
        let mut events = self.events.lock().unwrap_or_else(|p| p.into_inner());
        events
            .entry(key.to_owned())
            .or_default()
            .push_back(Instant::now());
    }

    /// Checks and, when allowed, counts the event.
    pub fn hit(&self, key: &str, max: u32) -> Result<(), Duration> {
        self.check(key, max)?;
        self.record(key);
        Ok(())
    }

    pub fn clear(&self, key: &str) {
        self.events
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .remove(key);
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
}
