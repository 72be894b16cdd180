//! The learner's queryables of its model and of suggestions.

use super::{handle, lock, query_encoding, reply, reply_error};
use crate::service::learner::{Learner, LearnerRequest};
use crate::transport::net::zerr;
use muster::error::{Error, Result};
use muster::message::bus::{Encoding, Keys};
use std::sync::{Arc, Mutex};
use zenoh::Wait;

/// The learner's queryable of its current model (`muster/<fleet>/model`).
pub(super) fn serve_model(
    session: &zenoh::Session,
    keys: &Keys,
    learner: &Arc<Mutex<Learner>>,
) -> Result<zenoh::query::Queryable<()>> {
    let learner = learner.clone();
    session
        .declare_queryable(keys.model.clone())
        .callback(move |q| {
            let mut enc = query_encoding(&q);
            // `?confidence`: the muster.model/4 document, in JSON (docs/bus.md).
            let req = if q.parameters().contains_key("confidence") {
                enc = Encoding::Json;
                LearnerRequest::ModelDocument
            } else {
                LearnerRequest::Model
            };
            let a = handle(&learner, req, &[], enc);
            reply(&q, a.body.unwrap_or_default(), a.is_error, enc, None);
        })
        .wait()
        .map_err(|e| zerr("queryable", e))
}

/// The learner's queryable of suggest requests (`muster/<fleet>/suggest`): the replicates
/// are copied under the learner's lock and the ranking runs without it.
pub(super) fn serve_suggest(
    session: &zenoh::Session,
    keys: &Keys,
    learner: &Arc<Mutex<Learner>>,
) -> Result<zenoh::query::Queryable<()>> {
    let learner = learner.clone();
    session
        .declare_queryable(keys.suggest.clone())
        .callback(move |q| {
            let enc = query_encoding(&q);
            let Some(payload) = q.payload() else {
                let e =
                    Error::Invalid("suggest needs a request (a pool of teams) as payload".into());
                return reply_error(&q, &e, enc);
            };
            let bytes = payload.to_bytes();
            let suggester = lock(&learner, "learner").and_then(|l| l.suggester());
            match suggester.and_then(|s| s.answer(&bytes, enc)) {
                Ok(body) => reply(&q, body, false, enc, None),
                Err(e) => reply_error(&q, &e, enc),
            }
        })
        .wait()
        .map_err(|e| zerr("queryable", e))
}
