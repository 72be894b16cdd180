//! The web side: one page (`/`), its event stream (`/events`, server-sent events: a
//! `snapshot` first, then `model`, `service`, `traffic`, `link` and `unreadable` updates as
//! they happen),
//! the state as JSON (`/api/snapshot`) and `/healthz`. Only GET is served; the page loads
//! nothing from elsewhere (its Content-Security-Policy says so).

use crate::hub::Hub;
use axum::extract::State;
use axum::http::header;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use axum::{Json, Router};
use futures_util::stream::{self, Stream};
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::broadcast::error::RecvError;

/// The page: HTML, CSS and script in one file, no build step.
pub const PAGE: &str = include_str!("page.html");

/// What the page may load: itself and its event stream, nothing else.
const CSP: &str = "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
                   connect-src 'self'; img-src 'self' data:; base-uri 'none'; form-action 'none'";

/// The dashboard's routes over `hub`.
pub fn router(hub: Arc<Hub>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/events", get(events))
        .route("/api/snapshot", get(snapshot))
        .route("/healthz", get(|| async { "ok" }))
        .with_state(hub)
}

async fn page() -> impl IntoResponse {
    (
        [
            (header::CONTENT_SECURITY_POLICY, CSP),
            (header::CACHE_CONTROL, "no-store"),
        ],
        Html(PAGE),
    )
}

async fn snapshot(State(hub): State<Arc<Hub>>) -> impl IntoResponse {
    Json(hub.subscribe().0)
}

fn event(name: &str, data: &serde_json::Value) -> Event {
    Event::default().event(name).data(data.to_string())
}

/// The page's stream: the snapshot, then every update; a page that fell more than the
/// hub's backlog behind gets a fresh snapshot instead of the updates it missed.
async fn events(State(hub): State<Arc<Hub>>) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let (snap, rx) = hub.subscribe();
    let first = Some(event("snapshot", &snap));
    let s = stream::unfold((first, rx, hub), |(first, mut rx, hub)| async move {
        if let Some(e) = first {
            return Some((Ok(e), (None, rx, hub)));
        }
        match rx.recv().await {
            Ok(u) => Some((Ok(event(u.event, &u.data)), (None, rx, hub))),
            Err(RecvError::Lagged(_)) => {
                let (snap, rx) = hub.subscribe();
                Some((Ok(event("snapshot", &snap)), (None, rx, hub)))
            }
            Err(RecvError::Closed) => None,
        }
    });
    Sse::new(s).keep_alive(KeepAlive::new().interval(Duration::from_secs(5)))
}
