//! Between the `muster_interfaces` types and muster's bus messages.
//!
//! The ROS 2 types carry matrices flat (row-major, with their dimensions); the bus
//! messages carry them as rows. A flat array whose length disagrees with its dimensions
//! is a `dimension_mismatch`; an unknown method, formula or objective an `invalid_input`.
//! Values (NaN, negative traits, infeasible sizes) are not checked here: the allocator and
//! the learner check them, and their error kinds reach the ROS 2 caller unchanged.

use crate::interfaces as ros;
use muster::demo::DemonstrationDoc;
use muster::error::{Error, Result};
use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster::message::bus::{DemoAck, DemoBatch, PROTOCOL_VERSION};
use muster::model::Model;

/// `data` (row-major, `rows`×`cols`) as rows, or a `dimension_mismatch` naming `what`.
pub fn rows<T: Copy>(what: &str, data: &[T], rows: u32, cols: u32) -> Result<Vec<Vec<T>>> {
    let (r, c) = (rows as usize, cols as usize);
    if r.checked_mul(c) != Some(data.len()) {
        return Err(Error::Dimension(format!(
            "{what} has {} values, its dimensions {rows}×{cols} want {}",
            data.len(),
            r.saturating_mul(c)
        )));
    }
    if c == 0 {
        return Ok(vec![Vec::new(); r]);
    }
    Ok(data.chunks(c).map(<[T]>::to_vec).collect())
}

/// Rows as one row-major array.
pub fn flat<T: Copy>(rows: &[Vec<T>]) -> Vec<T> {
    rows.iter().flatten().copied().collect()
}

fn optional<T: std::str::FromStr<Err = Error>>(s: &str) -> Result<Option<T>> {
    if s.is_empty() {
        Ok(None)
    } else {
        s.parse().map(Some)
    }
}

/// A ROS 2 allocation request as muster's.
pub fn allocate_request(r: &ros::AllocateRequest) -> Result<AllocateRequest> {
    let t = &r.team;
    let q = rows("team.q", &t.q, t.species, t.traits)?;
    if t.available.len() != t.species as usize {
        return Err(Error::Dimension(format!(
            "team.available has {} counts for {} species",
            t.available.len(),
            t.species
        )));
    }
    if !r.task_size.len().is_multiple_of(2) {
        return Err(Error::Dimension(format!(
            "task_size has {} values; it is M×2 ([lo, hi] per task)",
            r.task_size.len()
        )));
    }
    let task_size =
        (!r.task_size.is_empty()).then(|| r.task_size.chunks(2).map(|p| [p[0], p[1]]).collect());
    let overrides = |what: &str, v: &[f64]| -> Result<Option<Vec<Vec<f64>>>> {
        if v.is_empty() {
            return Ok(None);
        }
        if r.tasks == 0 {
            return Err(Error::Dimension(format!(
                "{what} is given but tasks is 0 (set tasks to M)"
            )));
        }
        rows(what, v, r.tasks, t.traits).map(Some)
    };
    Ok(AllocateRequest {
        protocol: Some(PROTOCOL_VERSION),
        q,
        available: t.available.clone(),
        assign_all: r.assign_all,
        task_size,
        top_k: (r.top_k > 0).then_some(r.top_k as usize),
        method: optional(&r.method)?,
        exact: r.heuristic.then_some(false),
        time_limit_ms: (r.time_limit_ms > 0).then_some(r.time_limit_ms),
        y_star: overrides("y_star", &r.y_star)?,
        weights: overrides("weights", &r.weights)?,
        formula: optional(&r.formula)?,
        objective: optional(&r.objective)?,
    })
}

/// muster's allocation reply (served by `by`) as a ROS 2 response.
pub fn allocate_response(reply: &AllocateReply, by: Option<&str>) -> ros::AllocateResponse {
    ros::AllocateResponse {
        ok: true,
        error_kind: String::new(),
        error_message: String::new(),
        tasks: reply.x.len() as u32,
        species: reply.x.first().map_or(0, Vec::len) as u32,
        x: flat(&reply.x),
        objective: reply.objective,
        lower_bound: reply.lower_bound,
        optimal: reply.optimal,
        gap: muster::message::status::gap(reply.objective, reply.lower_bound),
        has_model_version: reply.model_version.is_some(),
        model_version: reply.model_version.unwrap_or(0),
        traits_used: reply.traits_used.iter().map(|&u| u as u32).collect(),
        served_by: by.unwrap_or_default().to_string(),
        solve_micros: reply.solve_micros,
    }
}

/// A refused allocation as a ROS 2 response: its error kind and message.
pub fn allocate_error(e: &Error) -> ros::AllocateResponse {
    ros::AllocateResponse {
        ok: false,
        error_kind: e.kind().to_string(),
        error_message: e.to_string(),
        ..Default::default()
    }
}

/// A ROS 2 demonstration as the bus's document (values are checked by the learner).
pub fn demonstration(d: &ros::Demonstration) -> Result<DemonstrationDoc> {
    if !d.available.is_empty() && d.available.len() != d.species as usize {
        return Err(Error::Dimension(format!(
            "available has {} counts for {} species",
            d.available.len(),
            d.species
        )));
    }
    Ok(DemonstrationDoc {
        q: rows("q", &d.q, d.species, d.traits)?,
        x: rows("x", &d.x, d.tasks, d.species)?,
        available: (!d.available.is_empty()).then(|| d.available.clone()),
    })
}

/// A batch of ROS 2 demonstrations as the bus's batch. One with inconsistent dimensions
/// refuses the whole batch (`item i: ...`), so that nothing of a malformed message is
/// applied; values are checked by the learner one by one.
pub fn batch(
    demos: &[ros::Demonstration],
    producer: Option<&str>,
    seq: Option<u64>,
) -> Result<DemoBatch> {
    let docs = demos
        .iter()
        .enumerate()
        .map(|(i, d)| demonstration(d).map_err(|e| e.at(muster::error::Location::Index(i))))
        .collect::<Result<Vec<_>>>()?;
    Ok(DemoBatch {
        protocol: Some(PROTOCOL_VERSION),
        producer: producer.map(str::to_string),
        seq,
        demos: docs,
    })
}

/// The learner's acknowledgement as a ROS 2 response.
pub fn submit_response(ack: &DemoAck) -> ros::SubmitDemonstrationsResponse {
    ros::SubmitDemonstrationsResponse {
        ok: true,
        error_kind: String::new(),
        error_message: String::new(),
        accepted: ack.accepted,
        rejected: ack.rejected.clone(),
        version: ack.version,
        demonstrations: ack.demonstrations,
        duplicate: ack.duplicate,
    }
}

/// A refused submission as a ROS 2 response.
pub fn submit_error(e: &Error) -> ros::SubmitDemonstrationsResponse {
    ros::SubmitDemonstrationsResponse {
        ok: false,
        error_kind: e.kind().to_string(),
        error_message: e.to_string(),
        ..Default::default()
    }
}

/// A model as its ROS 2 message (the whole document in `document_json`).
pub fn model(m: &Model) -> ros::Model {
    ros::Model {
        version: m.version,
        demonstrations: m.demonstrations,
        kind: m.kind().name().to_string(),
        formula: m.params.formula.name().to_string(),
        tasks: m.tasks as u32,
        traits: m.traits as u32,
        weights: flat(&m.weights),
        y_star: flat(&m.y_star),
        task_names: m.task_names.clone().unwrap_or_default(),
        trait_names: m.trait_names.clone().unwrap_or_default(),
        learner: m.learner.clone().unwrap_or_default(),
        document_json: serde_json::to_string(m).expect("models serialize to JSON"),
    }
}

/// A status report (JSON, `muster.status/1`; another format is refused) as its ROS 2
/// message.
pub fn status(json: &[u8]) -> Result<ros::StatusReport> {
    let s = muster::message::status::Status::from_json(json)?;
    Ok(ros::StatusReport {
        role: s.role,
        id: s.id,
        seq: s.seq,
        model_version: s.model_version.unwrap_or(0),
        published_ms: s.published_ms,
        report_json: String::from_utf8_lossy(json).into_owned(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn team() -> ros::Team {
        ros::Team {
            species: 2,
            traits: 3,
            q: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            available: vec![3, 4],
            ..Default::default()
        }
    }

    #[test]
    fn flat_matrices_are_row_major() {
        let r = allocate_request(&ros::AllocateRequest {
            team: team(),
            task_size: vec![1, 2, 0, 5],
            tasks: 2,
            y_star: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            ..Default::default()
        })
        .unwrap();
        assert_eq!(r.q, vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]);
        assert_eq!(r.task_size, Some(vec![[1, 2], [0, 5]]));
        assert_eq!(
            r.y_star,
            Some(vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]])
        );
        assert_eq!(r.weights, None);
        assert_eq!((r.method, r.formula, r.objective), (None, None, None));
        assert_eq!((r.exact, r.time_limit_ms, r.top_k), (None, None, None));
        assert_eq!(flat(&r.q), team().q);
    }

    #[test]
    fn defaults_and_names_map_to_the_bus_request() {
        let r = allocate_request(&ros::AllocateRequest {
            team: team(),
            method: "no_preference".into(),
            formula: "paper".into(),
            objective: "task_norms".into(),
            heuristic: true,
            time_limit_ms: 250,
            top_k: 2,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(r.method, Some(muster::infer::Method::NoPreference));
        assert_eq!(r.formula, Some(muster::infer::Formula::Paper));
        assert_eq!(r.objective, Some(muster::allocate::Objective::TaskNorms));
        assert_eq!(
            (r.exact, r.time_limit_ms, r.top_k),
            (Some(false), Some(250), Some(2))
        );
    }

    #[test]
    fn bad_shapes_and_names_get_their_error_kinds() {
        let cases: Vec<(ros::AllocateRequest, &str)> = vec![
            (
                ros::AllocateRequest {
                    team: ros::Team {
                        q: vec![1.0; 5],
                        ..team()
                    },
                    ..Default::default()
                },
                "dimension_mismatch",
            ),
            (
                ros::AllocateRequest {
                    team: ros::Team {
                        available: vec![1],
                        ..team()
                    },
                    ..Default::default()
                },
                "dimension_mismatch",
            ),
            (
                ros::AllocateRequest {
                    team: team(),
                    task_size: vec![1, 2, 3],
                    ..Default::default()
                },
                "dimension_mismatch",
            ),
            (
                ros::AllocateRequest {
                    team: team(),
                    weights: vec![1.0; 3],
                    ..Default::default()
                },
                "dimension_mismatch",
            ),
            (
                ros::AllocateRequest {
                    team: team(),
                    tasks: 2,
                    weights: vec![1.0; 5],
                    ..Default::default()
                },
                "dimension_mismatch",
            ),
            (
                ros::AllocateRequest {
                    team: team(),
                    method: "telepathy".into(),
                    ..Default::default()
                },
                "invalid_input",
            ),
            (
                ros::AllocateRequest {
                    team: team(),
                    objective: "l1".into(),
                    ..Default::default()
                },
                "invalid_input",
            ),
        ];
        for (req, kind) in cases {
            let e = allocate_request(&req).unwrap_err();
            assert_eq!(e.kind(), kind, "{req:?}: {e}");
            let resp = allocate_error(&e);
            assert!(!resp.ok);
            assert_eq!(resp.error_kind, kind);
            assert_eq!(resp.error_message, e.to_string());
        }
        // A huge dimension product does not overflow.
        let e = rows("q", &[1.0], u32::MAX, u32::MAX).unwrap_err();
        assert_eq!(e.kind(), "dimension_mismatch");
    }

    #[test]
    fn a_reply_carries_its_gap_version_and_replica() {
        let reply = AllocateReply {
            x: vec![vec![1, 0], vec![2, 3]],
            objective: 2.0,
            lower_bound: 1.5,
            optimal: false,
            model_version: Some(7),
            traits_used: vec![0, 2],
            solve_micros: 42,
        };
        let r = allocate_response(&reply, Some("allocator-a"));
        assert_eq!((r.tasks, r.species, r.x.clone()), (2, 2, vec![1, 0, 2, 3]));
        assert_eq!(r.gap, 0.25); // (2 − 1.5) / 2, by hand
        assert!(r.ok && r.has_model_version && r.model_version == 7);
        assert_eq!(
            (r.traits_used, r.served_by.as_str()),
            (vec![0, 2], "allocator-a")
        );
        let none = allocate_response(
            &AllocateReply {
                model_version: None,
                ..reply
            },
            None,
        );
        assert!(!none.has_model_version && none.served_by.is_empty());
    }

    #[test]
    fn a_batch_keeps_values_for_the_learner_and_refuses_bad_shapes() {
        let good = ros::Demonstration {
            tasks: 1,
            species: 2,
            traits: 1,
            x: vec![1, 2],
            q: vec![f64::NAN, 1.0],
            available: vec![],
        };
        // A NaN is the learner's to reject (per item); the shape is ours.
        let b = batch(std::slice::from_ref(&good), Some("p"), Some(3)).unwrap();
        assert_eq!((b.producer.as_deref(), b.seq), (Some("p"), Some(3)));
        assert_eq!(b.demos[0].x, vec![vec![1, 2]]);
        assert!(b.demos[0].q[0][0].is_nan() && b.demos[0].available.is_none());
        let bad = ros::Demonstration {
            x: vec![1],
            ..good.clone()
        };
        let e = batch(&[good.clone(), bad], None, None).unwrap_err();
        assert_eq!(e.kind(), "dimension_mismatch");
        assert!(e.to_string().starts_with("item 1:"), "{e}");
        let e = batch(
            &[ros::Demonstration {
                available: vec![1],
                ..good
            }],
            None,
            None,
        )
        .unwrap_err();
        assert_eq!(e.kind(), "dimension_mismatch");
    }

    #[test]
    fn a_model_message_is_the_model_flattened() {
        let mut acc = muster::Accumulator::new();
        for d in &two_demos() {
            acc.add(d).unwrap();
        }
        let stats = acc.statistics().unwrap();
        let m = Model::from_statistics(&stats, muster::WeightParams::scaled(), 4);
        let r = model(&m);
        assert_eq!(
            (r.tasks, r.traits, r.demonstrations, r.version),
            (2, 2, 2, 4)
        );
        assert_eq!(r.weights, flat(&m.weights));
        assert_eq!(r.y_star, flat(&m.y_star));
        assert_eq!(
            (r.kind.as_str(), r.formula.as_str()),
            ("cv_formula", "scaled")
        );
        let back: Model = serde_json::from_str(&r.document_json).unwrap();
        assert_eq!(back.weights, m.weights);
    }

    #[test]
    fn status_reports_keep_their_json_and_refuse_other_formats() {
        let mut st = muster::message::status::Status::empty();
        (st.role, st.id, st.seq, st.model_version) = ("allocator".into(), "a1".into(), 3, Some(9));
        let json = st.to_json();
        let r = status(&json).unwrap();
        assert_eq!(
            (r.role.as_str(), r.id.as_str(), r.seq, r.model_version),
            ("allocator", "a1", 3, 9)
        );
        assert_eq!(r.report_json.as_bytes(), &json[..]);
        st.format = "muster.status/9".into();
        assert_eq!(
            status(&st.to_json()).unwrap_err().kind(),
            "protocol_mismatch"
        );
    }

    fn two_demos() -> Vec<muster::demo::Demonstration> {
        [(1.0, 2), (3.0, 1)]
            .into_iter()
            .map(|(v, n)| {
                DemonstrationDoc {
                    q: vec![vec![v, 1.0], vec![2.0, v]],
                    x: vec![vec![n, 1], vec![1, n]],
                    available: None,
                }
                .try_into()
                .unwrap()
            })
            .collect()
    }
}
