//! What the dashboard knows of a fleet, kept from what it observes on the bus: the latest
//! model and the history of its weights, the services seen (alive or gone) with their
//! status reports, the allocation traffic and the last allocations.
//!
//! [`FleetView`] knows no transport: [`crate::watch`] feeds it [`Observation`]s, and every
//! change comes back as an [`Update`] (an event name and its JSON data) that the server
//! forwards to the pages; [`FleetView::snapshot`] is the whole state, which a page gets
//! first. Times are milliseconds since the Unix epoch.
//!
//! Rules:
//! * A model *published* on `weights` replaces the current one when its version differs:
//!   a learner's publications arrive in order, so a lower version means the learner
//!   started over (restarted without its state), and the history starts over too (the
//!   restart is kept in `restarts`). A model from a `model` *query* is taken only when
//!   newer, since a reply can be overtaken by a publication.
//! * A model's confidence (published on `confidence`, beside its update) is added to the
//!   current model and its history point when their versions agree, whichever came first.
//! * The history keeps one point per version seen, at most [`HISTORY_POINTS`]; past it,
//!   every second point is dropped (the first and the last stay), so a long run keeps its
//!   whole span at a coarser grain.
//! * A service is known from its liveliness token or its first status report; when its
//!   token is withdrawn it is kept, marked gone, for [`GONE_KEPT_MS`].

use muster::message::status::{RecentAllocation, Status};
use muster::model::Model;
use serde::Serialize;
use serde_json::{json, Value};
use std::collections::{BTreeMap, VecDeque};

/// Most points of the weights' history.
pub const HISTORY_POINTS: usize = 300;

/// Points of the fleet's request-rate history.
pub const TRAFFIC_POINTS: usize = 120;

/// How long a gone service stays on the page, ms.
pub const GONE_KEPT_MS: u64 = 10 * 60 * 1000;

/// Allocations shown.
pub const RECENT_SHOWN: usize = 10;

/// Something the dashboard observed on the bus.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum Observation {
    /// A model, published on `weights` (`published: true`, with its publication time in
    /// µs when the learner stamped it) or answered to a `model` query.
    Model {
        /// The model.
        model: Box<Model>,
        /// Whether it was a publication (else a query reply).
        published: bool,
        /// Publication time, µs since the Unix epoch.
        published_us: Option<u64>,
    },
    /// A status report.
    Status(Box<Status>),
    /// A liveliness token appeared (`alive`) or was withdrawn.
    Alive {
        /// `learner` or `allocator`.
        role: String,
        /// The service's id.
        id: String,
        /// Whether it appeared.
        alive: bool,
    },
    /// Whether the dashboard's zenoh session reaches any router or peer.
    Link {
        /// Whether it does.
        connected: bool,
    },
}

/// A change, as an event for the pages: its name and its data.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// `model`, `service`, `traffic`, `link` or `snapshot` (and `unreadable`, from
    /// [`crate::hub::Hub::unreadable`]).
    pub event: &'static str,
    /// The event's data.
    pub data: Value,
}

/// The current model, as the page shows it.
#[derive(Debug, Clone, Serialize)]
struct ModelView {
    version: u64,
    demonstrations: u64,
    tasks: usize,
    traits: usize,
    weights: Vec<Vec<f64>>,
    y_star: Vec<Vec<f64>>,
    formula: String,
    kind: &'static str,
    params: muster::infer::WeightParams,
    half_life: Option<f64>,
    task_names: Option<Vec<String>>,
    trait_names: Option<Vec<String>>,
    learner: Option<String>,
    /// When the learner published it (ms), when stamped.
    published_ms: Option<f64>,
    /// When the dashboard received it (ms).
    received_ms: u64,
    /// How sure the model is, when its learner publishes a confidence.
    confidence: Option<ConfidenceView>,
}

/// A model's confidence, as the page shows it (docs/confidence.md).
#[derive(Debug, Clone, Serialize)]
struct ConfidenceView {
    level: f64,
    replicates: usize,
    order_probability: Vec<f64>,
}

/// One point of the weights' history.
#[derive(Debug, Clone, Serialize)]
struct HistoryPoint {
    version: u64,
    n: u64,
    t_ms: u64,
    weights: Vec<Vec<f64>>,
    /// The weights' intervals, when the model had a confidence.
    #[serde(skip_serializing_if = "Option::is_none")]
    lo: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hi: Option<Vec<Vec<f64>>>,
}

/// A learner restart seen.
#[derive(Debug, Clone, Serialize)]
struct Restart {
    at_ms: u64,
    from_version: u64,
    to_version: u64,
    learner: Option<String>,
}

fn confidence_view(c: &muster::infer::confidence::Intervals) -> ConfidenceView {
    ConfidenceView {
        level: c.level,
        replicates: c.replicates,
        order_probability: c.order_probability.clone(),
    }
}

/// A service seen.
#[derive(Debug, Clone, Serialize)]
struct Service {
    role: String,
    id: String,
    alive: bool,
    /// When its token was seen, ms.
    since_ms: Option<u64>,
    /// When its token was withdrawn, ms.
    gone_ms: Option<u64>,
    /// When its last report arrived, ms.
    reported_ms: Option<u64>,
    /// Its last report.
    report: Option<Status>,
}

/// A point of the fleet's traffic: requests per second over all allocators' last windows.
#[derive(Debug, Clone, Serialize)]
struct TrafficPoint {
    t_ms: u64,
    rps: f64,
    errors_ps: f64,
}

/// The dashboard's state.
#[derive(Debug)]
pub struct FleetView {
    fleet: String,
    connected: bool,
    link_since_ms: u64,
    model: Option<ModelView>,
    history: Vec<HistoryPoint>,
    restarts: Vec<Restart>,
    services: BTreeMap<(String, String), Service>,
    traffic: VecDeque<TrafficPoint>,
    recent: Vec<(String, RecentAllocation)>,
}

impl FleetView {
    /// The view of `fleet`, empty, as of `now_ms`.
    pub fn new(fleet: &str, now_ms: u64) -> FleetView {
        FleetView {
            fleet: fleet.to_string(),
            connected: false,
            link_since_ms: now_ms,
            model: None,
            history: Vec::new(),
            restarts: Vec::new(),
            services: BTreeMap::new(),
            traffic: VecDeque::new(),
            recent: Vec::new(),
        }
    }

    /// The version of the current model.
    pub fn model_version(&self) -> Option<u64> {
        self.model.as_ref().map(|m| m.version)
    }

    /// Apply one observation made at `now_ms`; the changes it made, as events.
    pub fn observe(&mut self, o: Observation, now_ms: u64) -> Vec<Update> {
        self.forget_gone(now_ms);
        match o {
            Observation::Model {
                model,
                published,
                published_us,
            } => self.on_model(*model, published, published_us, now_ms),
            Observation::Status(s) => self.on_status(*s, now_ms),
            Observation::Alive { role, id, alive } => self.on_alive(role, id, alive, now_ms),
            Observation::Link { connected } => {
                if connected == self.connected {
                    return Vec::new();
                }
                self.connected = connected;
                self.link_since_ms = now_ms;
                vec![Update {
                    event: "link",
                    data: self.link_json(),
                }]
            }
        }
    }

    fn on_model(
        &mut self,
        m: Model,
        published: bool,
        published_us: Option<u64>,
        now_ms: u64,
    ) -> Vec<Update> {
        let current = self.model.as_ref().map(|c| c.version);
        let restarted = match current {
            None => false,
            Some(v) if m.version == v => return self.on_confidence(m),
            Some(v) if m.version > v => false,
            // Older: a learner that started over, unless it is a query's late reply.
            Some(_) if !published => return Vec::new(),
            Some(_) => true,
        };
        if let Some(from) = current.filter(|_| restarted) {
            self.restarts.push(Restart {
                at_ms: now_ms,
                from_version: from,
                to_version: m.version,
                learner: m.learner.clone(),
            });
            self.history.clear();
        }
        let view = ModelView {
            version: m.version,
            demonstrations: m.demonstrations,
            tasks: m.tasks,
            traits: m.traits,
            formula: m.params.formula.to_string(),
            kind: m.kind().name(),
            params: m.params,
            half_life: m.half_life,
            task_names: m.task_names.clone(),
            trait_names: m.trait_names.clone(),
            learner: m.learner.clone(),
            published_ms: published_us.map(|us| us as f64 / 1000.0),
            received_ms: now_ms,
            weights: m.weights,
            y_star: m.y_star,
            confidence: m.confidence.as_ref().map(confidence_view),
        };
        let point = HistoryPoint {
            version: view.version,
            n: view.demonstrations,
            t_ms: now_ms,
            weights: view.weights.clone(),
            lo: m.confidence.as_ref().map(|c| c.weights_lo.clone()),
            hi: m.confidence.as_ref().map(|c| c.weights_hi.clone()),
        };
        self.history.push(point.clone());
        if self.history.len() > HISTORY_POINTS {
            thin(&mut self.history);
        }
        self.model = Some(view);
        if restarted {
            return vec![self.snapshot_update()];
        }
        vec![Update {
            event: "model",
            data: json!({ "model": self.model, "point": point }),
        }]
    }

    /// The current version again, now with its confidence (the learner publishes the
    /// model's document beside its update, in either order): the confidence is added to
    /// the model and its history point, announced as a `model` event that replaces the
    /// last point. Without a confidence, or when it has one already, nothing changes.
    fn on_confidence(&mut self, m: Model) -> Vec<Update> {
        let (Some(view), Some(c)) = (self.model.as_mut(), m.confidence) else {
            return Vec::new();
        };
        if view.confidence.is_some() || view.tasks != m.tasks || view.traits != m.traits {
            return Vec::new();
        }
        view.confidence = Some(confidence_view(&c));
        let Some(point) = self.history.last_mut().filter(|p| p.version == m.version) else {
            return Vec::new();
        };
        (point.lo, point.hi) = (Some(c.weights_lo), Some(c.weights_hi));
        vec![Update {
            event: "model",
            data: json!({ "model": self.model, "point": point, "replace": true }),
        }]
    }

    fn service(&mut self, role: &str, id: &str) -> &mut Service {
        self.services
            .entry((role.to_string(), id.to_string()))
            .or_insert_with(|| Service {
                role: role.to_string(),
                id: id.to_string(),
                alive: false,
                since_ms: None,
                gone_ms: None,
                reported_ms: None,
                report: None,
            })
    }

    fn on_alive(&mut self, role: String, id: String, alive: bool, now_ms: u64) -> Vec<Update> {
        let s = self.service(&role, &id);
        if s.alive == alive && (alive || s.gone_ms.is_some()) {
            return Vec::new();
        }
        s.alive = alive;
        if alive {
            s.since_ms = Some(now_ms);
            s.gone_ms = None;
        } else {
            s.gone_ms = Some(now_ms);
        }
        let data = serde_json::to_value(&*s).expect("a service serialises");
        let mut out = vec![Update {
            event: "service",
            data,
        }];
        if role == "allocator" && !alive {
            // Its traffic is no longer the fleet's.
            out.push(self.traffic_update(now_ms));
        }
        out
    }

    fn on_status(&mut self, st: Status, now_ms: u64) -> Vec<Update> {
        let (role, id) = (st.role.clone(), st.id.clone());
        let is_allocator = st.allocator.is_some();
        if let Some(a) = &st.allocator {
            for r in &a.recent {
                let seen = self
                    .recent
                    .iter()
                    .any(|(who, x)| *who == id && x.at_ms == r.at_ms && x.solve_us == r.solve_us);
                if !seen {
                    self.recent.push((id.clone(), r.clone()));
                }
            }
            self.recent.sort_by_key(|(_, r)| r.at_ms);
            let extra = self.recent.len().saturating_sub(RECENT_SHOWN);
            self.recent.drain(..extra);
        }
        let s = self.service(&role, &id);
        s.reported_ms = Some(now_ms);
        s.report = Some(st);
        let data = serde_json::to_value(&*s).expect("a service serialises");
        let mut out = vec![Update {
            event: "service",
            data,
        }];
        if is_allocator {
            out.push(self.traffic_update(now_ms));
        }
        out
    }

    /// A new traffic point from the allocators alive, with the last allocations and the
    /// error counts.
    fn traffic_update(&mut self, now_ms: u64) -> Update {
        let (mut rps, mut eps) = (0.0, 0.0);
        for s in self
            .services
            .values()
            .filter(|s| s.alive || s.gone_ms.is_none())
        {
            if let Some(a) = s.report.as_ref().and_then(|r| r.allocator.as_ref()) {
                if a.window.ms > 0 {
                    rps += a.window.served as f64 * 1000.0 / a.window.ms as f64;
                    eps += a.window.errors as f64 * 1000.0 / a.window.ms as f64;
                }
            }
        }
        self.traffic.push_back(TrafficPoint {
            t_ms: now_ms,
            rps,
            errors_ps: eps,
        });
        if self.traffic.len() > TRAFFIC_POINTS {
            self.traffic.pop_front();
        }
        Update {
            event: "traffic",
            data: self.traffic_json(),
        }
    }

    fn traffic_json(&self) -> Value {
        let mut by_kind = BTreeMap::<String, u64>::new();
        for s in self.services.values() {
            if let Some(a) = s.report.as_ref().and_then(|r| r.allocator.as_ref()) {
                for (k, n) in &a.errors_by_kind {
                    *by_kind.entry(k.clone()).or_default() += n;
                }
            }
        }
        let recent: Vec<Value> = self
            .recent
            .iter()
            .map(|(who, r)| json!({ "replica": who, "allocation": r }))
            .collect();
        json!({
            "points": self.traffic,
            "errors_by_kind": by_kind,
            "recent": recent,
        })
    }

    fn link_json(&self) -> Value {
        json!({ "connected": self.connected, "since_ms": self.link_since_ms })
    }

    /// Drop the services gone for longer than [`GONE_KEPT_MS`].
    fn forget_gone(&mut self, now_ms: u64) {
        self.services.retain(|_, s| {
            s.gone_ms
                .is_none_or(|g| now_ms.saturating_sub(g) < GONE_KEPT_MS)
        });
    }

    /// The whole state, as the page's first event.
    pub fn snapshot(&self) -> Value {
        json!({
            "fleet": self.fleet,
            "link": self.link_json(),
            "model": self.model,
            "history": self.history,
            "restarts": self.restarts,
            "services": self.services.values().collect::<Vec<_>>(),
            "traffic": self.traffic_json(),
        })
    }

    fn snapshot_update(&self) -> Update {
        Update {
            event: "snapshot",
            data: self.snapshot(),
        }
    }
}

/// Drop every second point, keeping the first and the last.
fn thin<T>(v: &mut Vec<T>) {
    let last = v.len() - 1;
    let mut i = 0;
    v.retain(|_| {
        let keep = i % 2 == 0 || i == last;
        i += 1;
        keep
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use muster::message::status::{AllocatorReport, Window, STATUS_FORMAT};

    fn model(version: u64, n: u64, learner: &str) -> Box<Model> {
        let mut acc = muster::Accumulator::new();
        let d = muster::Demonstration::new(
            nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 1.0]),
            nalgebra::DMatrix::from_row_slice(1, 2, &[1, 1]),
            None,
        )
        .unwrap();
        acc.add(&d).unwrap();
        let stats = acc.statistics().unwrap();
        let mut m = Model::from_statistics(&stats, muster::WeightParams::default(), version);
        m.demonstrations = n;
        m.learner = Some(learner.into());
        Box::new(m)
    }

    fn published(v: u64, n: u64, learner: &str) -> Observation {
        Observation::Model {
            model: model(v, n, learner),
            published: true,
            published_us: Some(1_000_500),
        }
    }

    #[test]
    fn models_build_a_history_and_a_restart_starts_it_over() {
        let mut f = FleetView::new("f", 0);
        let u = f.observe(published(1, 10, "l1"), 5);
        assert_eq!(u[0].event, "model");
        assert_eq!(u[0].data["model"]["published_ms"], 1000.5);
        assert!(
            f.observe(published(1, 10, "l1"), 6).is_empty(),
            "same version"
        );
        f.observe(published(2, 20, "l1"), 7);
        // A query's late reply of an older version is not a restart.
        let late = Observation::Model {
            model: model(1, 10, "l1"),
            published: false,
            published_us: None,
        };
        assert!(f.observe(late, 8).is_empty());
        assert_eq!(f.snapshot()["history"].as_array().unwrap().len(), 2);
        // A publication of a lower version is: the history starts over.
        let u = f.observe(published(1, 5, "l2"), 9);
        assert_eq!(u[0].event, "snapshot");
        let s = f.snapshot();
        assert_eq!(s["history"].as_array().unwrap().len(), 1);
        assert_eq!(s["restarts"][0]["from_version"], 2);
        assert_eq!(s["model"]["learner"], "l2");
    }

    /// `model` with a confidence whose intervals are the weights ± 0.1.
    fn with_confidence(mut m: Box<Model>) -> Box<Model> {
        let shift = |d: f64| -> Vec<Vec<f64>> {
            m.weights
                .iter()
                .map(|r| r.iter().map(|w| w + d).collect())
                .collect()
        };
        m.confidence = Some(muster::infer::confidence::Intervals {
            method: muster::infer::confidence::IntervalMethod::PoissonBootstrap,
            level: 0.9,
            replicates: 200,
            weights_lo: shift(-0.1),
            weights_hi: shift(0.1),
            y_star_lo: m.y_star.clone(),
            y_star_hi: m.y_star.clone(),
            order_probability: vec![0.75],
        });
        m
    }

    /// The confidence of the current version, whichever of the model's update and its
    /// document comes first, ends on the model and its history point, and only once.
    #[test]
    fn a_confidence_joins_its_model_whichever_comes_first() {
        let doc = |v| Observation::Model {
            model: with_confidence(model(v, 10, "l1")),
            published: true,
            published_us: None,
        };
        let mut f = FleetView::new("f", 0);
        f.observe(published(1, 10, "l1"), 1);
        let u = f.observe(doc(1), 2);
        assert_eq!((u.len(), u[0].event), (1, "model"));
        assert_eq!(u[0].data["replace"], true);
        assert_eq!(
            u[0].data["model"]["confidence"]["order_probability"][0],
            0.75
        );
        let s = f.snapshot();
        assert_eq!(s["history"].as_array().unwrap().len(), 1);
        let lo = s["history"][0]["lo"][0][0].as_f64().unwrap();
        let w = s["history"][0]["weights"][0][0].as_f64().unwrap();
        assert!((w - lo - 0.1).abs() < 1e-12);
        assert!(f.observe(doc(1), 3).is_empty(), "only once");
        // The document first: the update of the same version after it changes nothing.
        let u = f.observe(doc(2), 4);
        assert_eq!(u[0].data.get("replace"), None);
        assert!(f.observe(published(2, 10, "l1"), 5).is_empty());
        let s = f.snapshot();
        assert_eq!(s["history"].as_array().unwrap().len(), 2);
        assert!(s["history"][1]["hi"].is_array());
        // A model without a confidence has no intervals in its point.
        f.observe(published(3, 10, "l1"), 6);
        assert!(f.snapshot()["history"][2].get("lo").is_none());
    }

    #[test]
    fn the_history_is_thinned_past_its_limit_keeping_both_ends() {
        let mut f = FleetView::new("f", 0);
        for v in 1..=(HISTORY_POINTS as u64 + 1) {
            f.observe(published(v, v, "l"), v);
        }
        let s = f.snapshot();
        let h = s["history"].as_array().unwrap();
        assert_eq!(h.len(), HISTORY_POINTS / 2 + 1);
        assert_eq!(h[0]["version"], 1);
        assert_eq!(h[h.len() - 1]["version"], HISTORY_POINTS as u64 + 1);
    }

    fn report(id: &str, version: u64, served: u64, window_ms: u64) -> Observation {
        let mut s = Status::empty();
        s.format = STATUS_FORMAT.into();
        s.role = "allocator".into();
        s.id = id.into();
        s.model_version = Some(version);
        s.allocator = Some(AllocatorReport {
            served,
            errors_by_kind: [("no_model".to_string(), 2)].into(),
            window: Window {
                ms: window_ms,
                served,
                ..Window::default()
            },
            ..AllocatorReport::default()
        });
        Observation::Status(Box::new(s))
    }

    #[test]
    fn services_come_and_go_and_traffic_sums_the_live_allocators() {
        let mut f = FleetView::new("f", 0);
        let alive = |id: &str, alive| Observation::Alive {
            role: "allocator".into(),
            id: id.into(),
            alive,
        };
        f.observe(alive("a", true), 1);
        f.observe(alive("b", true), 1);
        f.observe(report("a", 3, 10, 1000), 2);
        let u = f.observe(report("b", 3, 30, 500), 3);
        let t = &u.iter().find(|u| u.event == "traffic").unwrap().data;
        // 10 per 1000 ms and 30 per 500 ms: 10 + 60 requests per second.
        assert_eq!(t["points"][1]["rps"], 70.0);
        assert_eq!(t["errors_by_kind"]["no_model"], 4);
        // b goes: marked gone, and its traffic leaves the sum.
        let u = f.observe(alive("b", false), 4);
        assert_eq!(u[0].data["alive"], false);
        assert_eq!(u[0].data["gone_ms"], 4);
        let t = &u.iter().find(|u| u.event == "traffic").unwrap().data;
        assert_eq!(t["points"][2]["rps"], 10.0);
        assert!(f.observe(alive("b", false), 5).is_empty());
        // Forgotten after GONE_KEPT_MS.
        f.observe(Observation::Link { connected: true }, 4 + GONE_KEPT_MS);
        let s = f.snapshot();
        let ids: Vec<&str> = s["services"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["id"].as_str().unwrap())
            .collect();
        assert_eq!(ids, ["a"]);
    }

    #[test]
    fn the_link_is_reported_when_it_changes() {
        let mut f = FleetView::new("f", 0);
        assert_eq!(
            f.observe(Observation::Link { connected: true }, 3)[0].data,
            json!({"connected": true, "since_ms": 3})
        );
        assert!(f
            .observe(Observation::Link { connected: true }, 4)
            .is_empty());
    }
}
