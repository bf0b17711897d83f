//! Binding the listener and serving the app; tests use the same path with port 0.

use std::net::SocketAddr;

use tokio::net::TcpListener;

use crate::config::Config;
use crate::http::{AppState, app};
use crate::store::{Store, StoreError};

#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    #[error("could not open the data folder: {0}")]
    Store(#[from] StoreError),
    #[error("could not listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
}

pub struct Application {
    listener: TcpListener,
    state: AppState,
}

impl Application {
    /// Opens the data folder (running migrations) and binds the address, so the caller
    /// knows the real port before serving.
    pub async fn build(config: Config) -> Result<Application, StartupError> {
        let store = Store::open_at(
            &config.data_dir,
            config.database_url.as_deref(),
            config.object_store.as_deref(),
        )
        .await?;
        let addr = config.bind;
        let listener = TcpListener::bind(addr)
            .await
            .map_err(|source| StartupError::Bind { addr, source })?;
        Ok(Application {
            listener,
            state: AppState::new(store, config),
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.listener
            .local_addr()
            .expect("a bound listener has an address")
    }

    pub fn store(&self) -> &Store {
        &self.state.store
    }

    /// Serves until Ctrl-C or SIGTERM, finishing requests in flight; the job workers stop
    /// taking jobs then (a job they hold is taken up again once its lease runs out).
    pub async fn run(self) -> std::io::Result<()> {
        let stop = tokio_util::sync::CancellationToken::new();
        crate::jobs::spawn(&self.state.store, self.state.config.workers, &stop);
        // Kept uploads whose confirmation never came go within the hour after they expire,
        // not only at the next start.
        let blobs = self.state.store.blobs.clone();
        let sweeping = stop.clone();
        tokio::spawn(async move {
            let mut hourly = tokio::time::interval(std::time::Duration::from_secs(3600));
            loop {
                tokio::select! {
                    _ = sweeping.cancelled() => break,
                    _ = hourly.tick() => {
                        if let Err(err) = blobs.sweep_kept().await {
                            tracing::warn!(%err, "could not sweep the kept uploads");
                        }
                    }
                }
            }
        });
        let service = app(self.state).into_make_service_with_connect_info::<SocketAddr>();
        let served = axum::serve(self.listener, service)
            .with_graceful_shutdown(shutdown_signal())
            .await;
        stop.cancel();
        served
    }
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}
