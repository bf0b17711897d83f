//! The CPU-heavy part of a request (an agreement report, an export, a dense table, an
//! interest-area report) runs here: on tokio's blocking threads, never on the async ones
//! that answer `/healthz`, logins and every other request meanwhile; and at most one such
//! part per core but one at once, so that a burst of reports waits its turn instead of
//! multiplying the memory each one takes, and one core is always left for the rest.

use std::io::{self, Write};
use std::sync::{Arc, LazyLock};

use bytes::Bytes;
use tokio::sync::{OwnedSemaphorePermit, Semaphore, mpsc};

use super::{AppError, AppResult};

/// One permit per core but one (at least one): more reports at once would only share the
/// cores and add their memory, and on a 2-core machine two reports at once left `/healthz`
/// waiting for a core.
static SLOTS: LazyLock<Arc<Semaphore>> = LazyLock::new(|| {
    let cores = std::thread::available_parallelism().map_or(2, usize::from);
    Arc::new(Semaphore::new(cores.saturating_sub(1).max(1)))
});

async fn slot() -> AppResult<OwnedSemaphorePermit> {
    SLOTS
        .clone()
        .acquire_owned()
        .await
        .map_err(|_| AppError::internal("the report slots are closed"))
}

/// Runs `work` on a blocking thread once a slot is free; its result.
pub async fn run<T: Send + 'static>(work: impl FnOnce() -> T + Send + 'static) -> AppResult<T> {
    let _slot = slot().await?;
    tokio::task::spawn_blocking(work)
        .await
        .map_err(|e| AppError::internal(format!("a report stopped: {e}")))
}

/// A chunk of a streamed answer; a few are in flight at most.
const CHUNK: usize = 64 << 10;
const CHUNKS_IN_FLIGHT: usize = 4;
/// How long a streamed answer waits for its reader to take a chunk before it gives up.
const READER_WAIT: std::time::Duration = std::time::Duration::from_secs(30);
/// The longest a streamed answer may take in all: a client that reads just fast enough
/// not to be given up on keeps a blocking thread no longer than this.
const STREAM_DEADLINE: std::time::Duration = std::time::Duration::from_secs(15 * 60);

/// Runs `write` on a blocking thread once a slot is free, its output handed on in chunks as
/// it comes: the answer's memory is a few chunks, whatever its length. The slot is held
/// while `write` works, not while it waits for a slow reader (which would keep everyone
/// else's reports waiting on one client that does not read); a reader that takes no chunk
/// for [`READER_WAIT`], or goes away, stops it.
pub async fn stream(
    write: impl FnOnce(&mut dyn Write) -> io::Result<()> + Send + 'static,
) -> AppResult<mpsc::Receiver<io::Result<Bytes>>> {
    let slot = slot().await?;
    let (tx, rx) = mpsc::channel(CHUNKS_IN_FLIGHT);
    let runtime = tokio::runtime::Handle::current();
    tokio::task::spawn_blocking(move || {
        let mut out = Chunks {
            buf: Vec::with_capacity(CHUNK),
            tx: tx.clone(),
            slot: Some(slot),
            runtime,
            deadline: std::time::Instant::now() + STREAM_DEADLINE,
        };
        let result = write(&mut out).and_then(|()| out.flush());
        drop(out.slot.take());
        if let Err(err) = result {
            // The reader learns the answer is cut short (the connection is closed, not
            // ended as if whole); when it is the reader that left, no one hears it.
            let told = tx.send(Err(err));
            let _ = out
                .runtime
                .block_on(async move { tokio::time::timeout(READER_WAIT, told).await });
        }
    });
    Ok(rx)
}

struct Chunks {
    buf: Vec<u8>,
    tx: mpsc::Sender<io::Result<Bytes>>,
    slot: Option<OwnedSemaphorePermit>,
    runtime: tokio::runtime::Handle,
    deadline: std::time::Instant,
}

impl Write for Chunks {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        self.buf.extend_from_slice(data);
        if self.buf.len() >= CHUNK {
            self.flush()?;
        }
        Ok(data.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        use mpsc::error::TrySendError;
        if self.buf.is_empty() {
            return Ok(());
        }
        if std::time::Instant::now() > self.deadline {
            return Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "the answer took longer than a stream may",
            ));
        }
        let chunk = Bytes::from(std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK)));
        let gone = || io::Error::new(io::ErrorKind::BrokenPipe, "the reader went away");
        match self.tx.try_send(Ok(chunk)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Closed(_)) => Err(gone()),
            Err(TrySendError::Full(chunk)) => {
                // The reader is behind: wait for it without the slot, then take one again.
                self.slot = None;
                let tx = self.tx.clone();
                let sent = self.runtime.block_on(async move {
                    tokio::time::timeout(READER_WAIT, tx.send(chunk)).await
                });
                match sent {
                    Ok(Ok(())) => {}
                    Ok(Err(_)) => return Err(gone()),
                    Err(_) => {
                        return Err(io::Error::new(
                            io::ErrorKind::TimedOut,
                            "the reader took nothing for 30 seconds",
                        ));
                    }
                }
                let slot = self.runtime.block_on(slot()).map_err(io::Error::other)?;
                self.slot = Some(slot);
                Ok(())
            }
        }
    }
}
