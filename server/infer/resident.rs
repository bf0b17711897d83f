//! The models held in memory, and the bounds every call into one runs under. An external
//! model is code from outside: its graph may loop for as long as its input says, so a call
//! runs on the blocking threads (never the async ones that answer `/healthz`), at most
//! [`Bounds::concurrent`] at once, and is stopped past [`Bounds::call`]. A model stopped
//! [`UNHEALTHY_AFTER`] times in a row is refused from then on. Only the most recently used
//! [`Bounds::resident`] models keep their sessions (and their file) in memory.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ort::session::RunOptions;
use tokio::sync::Semaphore;

use super::{InferError, InferResult, Loaded};

/// Calls in a row past the time bound after which a model is refused.
pub const UNHEALTHY_AFTER: u32 = 3;

/// What one process allows the models it runs.
#[derive(Debug, Clone, Copy)]
pub struct Bounds {
    /// The longest one call may take, waiting for a free slot included.
    pub call: Duration,
    /// Models whose sessions stay loaded; the least recently used beyond this are dropped
    /// and loaded again when next asked.
    pub resident: usize,
    /// Calls running at once, over every model.
    pub concurrent: usize,
}

impl Default for Bounds {
    fn default() -> Bounds {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Bounds {
            call: Duration::from_secs(5),
            resident: 16,
            // A call is mostly one core's work; twice the cores keeps them busy while some
            // calls wait for a session, and no more threads than that can be held by a
            // model that never answers.
            concurrent: (2 * cores).max(4),
        }
    }
}

struct Entry {
    loaded: Arc<Loaded>,
    used: u64,
}

#[derive(Default)]
struct Held {
    loaded: HashMap<String, Entry>,
    /// A clock of uses, to find the least recently used model.
    tick: u64,
    /// Calls in a row that ran past the bound, per model file; kept when the sessions are
    /// dropped, so that dropping them does not make a bad model good.
    timeouts: HashMap<String, u32>,
}

/// The loaded models, by the checksum of their file.
pub struct Pools {
    bounds: Bounds,
    held: Mutex<Held>,
    calls: Arc<Semaphore>,
}

impl Default for Pools {
    fn default() -> Pools {
        Pools::new(Bounds::default())
    }
}

impl Pools {
    pub fn new(bounds: Bounds) -> Pools {
        Pools {
            calls: Arc::new(Semaphore::new(bounds.concurrent.max(1))),
            held: Mutex::default(),
            bounds,
        }
    }

    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The model's sessions if they are loaded; refused once the model has been stopped too
    /// often.
    pub fn get(&self, key: &str) -> InferResult<Option<Arc<Loaded>>> {
        let mut held = self.held.lock().expect("pools lock");
        self.refuse_unhealthy(&held, key)?;
        held.tick += 1;
        let tick = held.tick;
        Ok(held.loaded.get_mut(key).map(|e| {
            e.used = tick;
            e.loaded.clone()
        }))
    }

    /// Keeps a model's sessions, dropping the least recently used model's beyond the bound.
    pub fn insert(&self, key: &str, loaded: Loaded) -> Arc<Loaded> {
        let loaded = Arc::new(loaded);
        let mut held = self.held.lock().expect("pools lock");
        held.tick += 1;
        let used = held.tick;
        held.loaded.insert(
            key.to_owned(),
            Entry {
                loaded: loaded.clone(),
                used,
            },
        );
        while held.loaded.len() > self.bounds.resident.max(1) {
            let oldest = held
                .loaded
                .iter()
                .min_by_key(|(_, e)| e.used)
                .map(|(k, _)| k.clone())
                .expect("more than one entry");
            // Calls running on it keep their Arc; the memory goes when they end.
            held.loaded.remove(&oldest);
        }
        loaded
    }

    /// Forgets a deleted model, its failures included.
    pub fn remove(&self, key: &str) {
        let mut held = self.held.lock().expect("pools lock");
        held.loaded.remove(key);
        held.timeouts.remove(key);
    }

    /// Whether a model's sessions are in memory now.
    pub fn is_resident(&self, key: &str) -> bool {
        self.held
            .lock()
            .expect("pools lock")
            .loaded
            .contains_key(key)
    }

    /// Runs `work` on a blocking thread under the bounds. `work` gets the run options to
    /// pass to ONNX Runtime, which stop it once the time is up; the answer is then a
    /// refusal, and, when the call is for a registered model (`key`), one more strike
    /// against it. The time a call waits for a slot is bounded apart and strikes no model:
    /// a slow model must not get the models queued behind it refused.
    pub async fn call<T: Send + 'static>(
        &self,
        key: Option<&str>,
        work: impl FnOnce(&RunOptions) -> InferResult<T> + Send + 'static,
    ) -> InferResult<T> {
        let limit = self.bounds.call;
        let ms = limit.as_millis();
        if let Some(key) = key {
            self.refuse_unhealthy(&self.held.lock().expect("pools lock"), key)?;
        }
        let permit = tokio::time::timeout(limit, self.calls.clone().acquire_owned())
            .await
            .map_err(|_| {
                InferError::Busy(format!(
                    "every inference slot stayed busy for {ms} ms; try again shortly"
                ))
            })?
            .expect("the semaphore is never closed");
        let stop = Arc::new(RunOptions::new().map_err(|e| InferError::Run(e.to_string()))?);
        let for_work = stop.clone();
        // The permit goes with the thread: a stopped call holds its slot until ONNX
        // Runtime has actually let go of it.
        let task = tokio::task::spawn_blocking(move || {
            let _slot = permit;
            work(&for_work)
        });
        match tokio::time::timeout(limit, task).await {
            Ok(joined) => {
                let result = joined.map_err(|e| InferError::Run(e.to_string()))?;
                if let Some(key) = key {
                    self.held.lock().expect("pools lock").timeouts.remove(key);
                }
                result
            }
            Err(_) => {
                // Checked by ONNX Runtime between nodes, loop iterations included.
                let _ = stop.terminate();
                let strikes = key.map_or(0, |key| {
                    let mut held = self.held.lock().expect("pools lock");
                    let n = held.timeouts.entry(key.to_owned()).or_default();
                    *n += 1;
                    let n = *n;
                    if n >= UNHEALTHY_AFTER {
                        held.loaded.remove(key);
                    }
                    n
                });
                Err(InferError::TimedOut(if strikes >= UNHEALTHY_AFTER {
                    format!(
                        "the model did not answer within {ms} ms, {strikes} calls in a row, and is refused from now on; a gaze model answers a window in well under a millisecond"
                    )
                } else {
                    format!(
                        "the model did not answer within {ms} ms and was stopped; a gaze model answers a window in well under a millisecond"
                    )
                }))
            }
        }
    }

    fn refuse_unhealthy(&self, held: &Held, key: &str) -> InferResult<()> {
        match held.timeouts.get(key) {
            Some(n) if *n >= UNHEALTHY_AFTER => Err(InferError::Unhealthy(format!(
                "this model was stopped after {n} calls in a row ran past {} ms and is refused until the server restarts, or until it is deleted and registered again",
                self.bounds.call.as_millis()
            ))),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::infer::pool::tests::{lstm_file, runtime, unbounded};

    #[test]
    fn only_the_most_recently_used_models_stay_loaded() {
        let pools = Pools::new(Bounds {
            resident: 2,
            ..Bounds::default()
        });
        let load = |seed| Loaded::new(runtime(), lstm_file(seed), &unbounded()).unwrap();
        pools.insert("a", load(1));
        pools.insert("b", load(2));
        // Asking for "a" makes "b" the least recently used.
        assert!(pools.get("a").unwrap().is_some());
        pools.insert("c", load(3));
        let resident: Vec<bool> = ["a", "b", "c"].map(|k| pools.is_resident(k)).into();
        assert_eq!(resident, [true, false, true]);
        assert!(pools.get("b").unwrap().is_none());
    }

    /// Work that ignores the stop signal still gets its answer at the bound.
    fn slow(_: &RunOptions) -> InferResult<()> {
        std::thread::sleep(Duration::from_millis(150));
        Ok(())
    }

    #[tokio::test]
    async fn calls_past_the_bound_are_refused_and_three_in_a_row_make_a_model_unhealthy() {
        let pools = Pools::new(Bounds {
            call: Duration::from_millis(30),
            resident: 4,
            concurrent: 4,
        });
        let timed_out = |r: InferResult<()>| matches!(r, Err(InferError::TimedOut(_)));
        // Two strikes, an answer in time, then two more: never three in a row.
        for _ in 0..2 {
            assert!(timed_out(pools.call(Some("m"), slow).await));
        }
        pools.call(Some("m"), |_| Ok(())).await.unwrap();
        for _ in 0..2 {
            assert!(timed_out(pools.call(Some("m"), slow).await));
        }
        assert!(pools.get("m").is_ok());
        // The third in a row.
        assert!(timed_out(pools.call(Some("m"), slow).await));
        assert!(matches!(pools.get("m"), Err(InferError::Unhealthy(_))));
        // An unregistered file's check counts against nothing; a deleted model is forgotten.
        assert!(timed_out(pools.call(None, slow).await));
        pools.remove("m");
        assert!(pools.get("m").unwrap().is_none());
    }

    #[tokio::test]
    async fn a_call_kept_waiting_by_a_slow_model_is_told_busy_and_its_model_not_struck() {
        let pools = Arc::new(Pools::new(Bounds {
            call: Duration::from_millis(40),
            resident: 4,
            concurrent: 1,
        }));
        for _ in 0..UNHEALTHY_AFTER {
            let slow = tokio::spawn({
                let pools = pools.clone();
                async move { pools.call(Some("bad"), slow).await }
            });
            tokio::time::sleep(Duration::from_millis(5)).await;
            // Behind the slow call: refused as busy, not as the good model's fault.
            let waited = pools.call(Some("good"), |_| Ok(())).await;
            assert!(matches!(waited, Err(InferError::Busy(_))), "{waited:?}");
            assert!(matches!(slow.await.unwrap(), Err(InferError::TimedOut(_))));
            // The slow work ignores the stop signal: let it give its slot back.
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        assert!(pools.get("good").is_ok());
        assert!(matches!(pools.get("bad"), Err(InferError::Unhealthy(_))));
        // And a refused model is refused at once, without a slot.
        let refused = pools.call(Some("bad"), |_| Ok(())).await;
        assert!(matches!(refused, Err(InferError::Unhealthy(_))));
    }

    #[tokio::test]
    async fn no_more_calls_run_at_once_than_the_bound() {
        let pools = Arc::new(Pools::new(Bounds {
            call: Duration::from_secs(5),
            resident: 4,
            concurrent: 2,
        }));
        let running = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let most = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let calls: Vec<_> = (0..8)
            .map(|_| {
                let (pools, running, most) = (pools.clone(), running.clone(), most.clone());
                tokio::spawn(async move {
                    pools
                        .call(None, move |_| {
                            use std::sync::atomic::Ordering::SeqCst;
                            let now = running.fetch_add(1, SeqCst) + 1;
                            most.fetch_max(now, SeqCst);
                            std::thread::sleep(Duration::from_millis(20));
                            running.fetch_sub(1, SeqCst);
                            Ok(())
                        })
                        .await
                })
            })
            .collect();
        for c in calls {
            c.await.unwrap().unwrap();
        }
        assert_eq!(most.load(std::sync::atomic::Ordering::SeqCst), 2);
    }
}
