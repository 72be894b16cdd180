//! The `muster_interfaces` package (ros2/muster_interfaces/) as Rust types.
//!
//! Each struct mirrors one `.msg` file, or one half of a `.srv` file, field for field and
//! in the same order: ros2-client serialises them with serde as CDR, which is positional,
//! so the order *is* the wire format. `tests::the_rust_types_follow_the_idl` reads the
//! `.msg`/`.srv` files and checks every field's name and type against these structs'
//! serde field names.
//!
//! Conventions (those of the IDL files): matrices are row-major `float64[]` / `uint32[]`
//! with their dimensions in fields of their own; an empty array or a zero means "the
//! default" where a field is optional.

use ros2_client::{Message, MessageTypeName, ServiceTypeName};
use serde::{Deserialize, Serialize};

/// The ROS 2 package of these types.
pub const PACKAGE: &str = "muster_interfaces";

/// `muster_interfaces/msg/Team`: S species of U traits and their availability.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Team {
    /// Number of species S (rows of `q`).
    pub species: u32,
    /// Number of traits U (columns of `q`).
    pub traits: u32,
    /// Q, S×U row-major.
    pub q: Vec<f64>,
    /// Agents available per species (S).
    pub available: Vec<u32>,
    /// Empty, or S names.
    pub species_names: Vec<String>,
    /// Empty, or U names.
    pub trait_names: Vec<String>,
}

/// `muster_interfaces/msg/Demonstration`: the allocation X an expert chose for team Q.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Demonstration {
    /// Number of tasks M.
    pub tasks: u32,
    /// Number of species S.
    pub species: u32,
    /// Number of traits U.
    pub traits: u32,
    /// X, M×S row-major.
    pub x: Vec<u32>,
    /// Q, S×U row-major.
    pub q: Vec<f64>,
    /// Empty, or S availabilities.
    pub available: Vec<u32>,
}
impl Message for Demonstration {}

/// `muster_interfaces/msg/Model`: the learner's model as allocation uses it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Model version.
    pub version: u64,
    /// Demonstrations N.
    pub demonstrations: u64,
    /// `cv_formula` or `inverse`.
    pub kind: String,
    /// `scaled` or `paper`.
    pub formula: String,
    /// Tasks M.
    pub tasks: u32,
    /// Traits U.
    pub traits: u32,
    /// W, M×U row-major.
    pub weights: Vec<f64>,
    /// Ŷ*, M×U row-major.
    pub y_star: Vec<f64>,
    /// Empty, or M names.
    pub task_names: Vec<String>,
    /// Empty, or U names.
    pub trait_names: Vec<String>,
    /// The publishing learner's id (empty when unknown).
    pub learner: String,
    /// The whole `muster.model/3` JSON document.
    pub document_json: String,
}
impl Message for Model {}

/// `muster_interfaces/msg/StatusReport`: a service's `muster.status/1` report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StatusReport {
    /// `learner` or `allocator`.
    pub role: String,
    /// The service's id.
    pub id: String,
    /// Report sequence number.
    pub seq: u64,
    /// Model version held (0: none).
    pub model_version: u64,
    /// Unix time of publication, ms.
    pub published_ms: u64,
    /// The whole report as JSON.
    pub report_json: String,
}
impl Message for StatusReport {}

/// `muster_interfaces/srv/Allocate` request.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AllocateRequest {
    /// The team.
    pub team: Team,
    /// Assign every available agent.
    pub assign_all: bool,
    /// M×2 row-major `[lo, hi]`, or empty.
    pub task_size: Vec<u32>,
    /// Keep the k traits of highest weight (0: all).
    pub top_k: u32,
    /// `METHOD_*` or empty.
    pub method: String,
    /// `FORMULA_*` or empty.
    pub formula: String,
    /// `OBJECTIVE_*` or empty.
    pub objective: String,
    /// Stop after rounding and local search.
    pub heuristic: bool,
    /// Time limit, ms (0: default).
    pub time_limit_ms: u64,
    /// Tasks M of the overrides (0 when neither is given).
    pub tasks: u32,
    /// Ŷ* override, M×U row-major, or empty.
    pub y_star: Vec<f64>,
    /// W override, M×U row-major, or empty.
    pub weights: Vec<f64>,
}
impl Message for AllocateRequest {}

/// `muster_interfaces/srv/Allocate` response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AllocateResponse {
    /// Whether the team was allocated.
    pub ok: bool,
    /// The error kind (`ERROR_*`), empty when `ok`.
    pub error_kind: String,
    /// The error message, empty when `ok`.
    pub error_message: String,
    /// Tasks M.
    pub tasks: u32,
    /// Species S.
    pub species: u32,
    /// X, M×S row-major.
    pub x: Vec<u32>,
    /// f(X).
    pub objective: f64,
    /// Proven lower bound.
    pub lower_bound: f64,
    /// Proven optimal.
    pub optimal: bool,
    /// Relative gap.
    pub gap: f64,
    /// Whether `model_version` is set.
    pub has_model_version: bool,
    /// Version of the model used.
    pub model_version: u64,
    /// Traits used.
    pub traits_used: Vec<u32>,
    /// The replica that served the request.
    pub served_by: String,
    /// Solver time, µs.
    pub solve_micros: u64,
}
impl Message for AllocateResponse {}

/// `muster_interfaces/srv/SubmitDemonstrations` request.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SubmitDemonstrationsRequest {
    /// Producer id (empty: anonymous).
    pub producer: String,
    /// Sequence number for the producer.
    pub seq: u64,
    /// The demonstrations.
    pub demonstrations: Vec<Demonstration>,
}
impl Message for SubmitDemonstrationsRequest {}

/// `muster_interfaces/srv/SubmitDemonstrations` response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SubmitDemonstrationsResponse {
    /// Whether the learner acknowledged the batch.
    pub ok: bool,
    /// The error kind, empty when `ok`.
    pub error_kind: String,
    /// The error message, empty when `ok`.
    pub error_message: String,
    /// Demonstrations accepted.
    pub accepted: u64,
    /// The rejected ones, with reasons.
    pub rejected: Vec<String>,
    /// Model version after the batch.
    pub version: u64,
    /// Demonstrations in the model after the batch.
    pub demonstrations: u64,
    /// Already applied before: acknowledged, not applied again.
    pub duplicate: bool,
}
impl Message for SubmitDemonstrationsResponse {}

/// The ROS 2 type name of a message of this package.
pub fn message_type(name: &str) -> MessageTypeName {
    MessageTypeName::new(PACKAGE, name)
}

/// The ROS 2 type name of a service of this package.
pub fn service_type(name: &str) -> ServiceTypeName {
    ServiceTypeName::new(PACKAGE, name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// `(type, name)` of each field, in order.
    type Fields = Vec<(String, String)>;

    /// The fields of an IDL file's part (`msg`, or a `.srv`'s request or response):
    /// `(type, name)` in order, constants and comments left out.
    fn idl_fields(text: &str) -> Fields {
        text.lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty() && !l.contains('='))
            .map(|l| {
                let mut it = l.split_whitespace();
                (
                    it.next().unwrap().to_string(),
                    it.next().unwrap().to_string(),
                )
            })
            .collect()
    }

    fn idl(path: &str) -> String {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/muster_interfaces/");
        std::fs::read_to_string(format!("{root}{path}")).unwrap()
    }

    /// The serde field names of a value, in serialisation order, with the IDL type each
    /// Rust value serialises as (from the JSON value's shape and the Rust field type).
    fn rust_fields<T: Serialize + Default>(types: &[&str]) -> Fields {
        // serde_json keeps struct field order with preserve_order off? It sorts maps, so
        // take the order from a serializer that records names instead.
        struct Names(Vec<String>);
        impl serde::Serializer for &mut Names {
            type Ok = ();
            type Error = serde::de::value::Error;
            type SerializeSeq = serde::ser::Impossible<(), Self::Error>;
            type SerializeTuple = serde::ser::Impossible<(), Self::Error>;
            type SerializeTupleStruct = serde::ser::Impossible<(), Self::Error>;
            type SerializeTupleVariant = serde::ser::Impossible<(), Self::Error>;
            type SerializeMap = serde::ser::Impossible<(), Self::Error>;
            type SerializeStruct = Self;
            type SerializeStructVariant = serde::ser::Impossible<(), Self::Error>;
            fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Self::Error> {
                Ok(self)
            }
            fn serialize_bool(self, _: bool) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_i8(self, _: i8) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_i16(self, _: i16) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_i32(self, _: i32) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_i64(self, _: i64) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_u8(self, _: u8) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_u16(self, _: u16) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_u32(self, _: u32) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_u64(self, _: u64) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_f32(self, _: f32) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_f64(self, _: f64) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_char(self, _: char) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_str(self, _: &str) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_bytes(self, _: &[u8]) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_none(self) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_unit(self) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_unit_struct(self, _: &'static str) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_unit_variant(
                self,
                _: &'static str,
                _: u32,
                _: &'static str,
            ) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_newtype_struct<T: ?Sized + Serialize>(
                self,
                _: &'static str,
                _: &T,
            ) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_newtype_variant<T: ?Sized + Serialize>(
                self,
                _: &'static str,
                _: u32,
                _: &'static str,
                _: &T,
            ) -> Result<(), Self::Error> {
                unimplemented!()
            }
            fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Self::Error> {
                unimplemented!()
            }
            fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Self::Error> {
                unimplemented!()
            }
            fn serialize_tuple_struct(
                self,
                _: &'static str,
                _: usize,
            ) -> Result<Self::SerializeTupleStruct, Self::Error> {
                unimplemented!()
            }
            fn serialize_tuple_variant(
                self,
                _: &'static str,
                _: u32,
                _: &'static str,
                _: usize,
            ) -> Result<Self::SerializeTupleVariant, Self::Error> {
                unimplemented!()
            }
            fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Self::Error> {
                unimplemented!()
            }
            fn serialize_struct_variant(
                self,
                _: &'static str,
                _: u32,
                _: &'static str,
                _: usize,
            ) -> Result<Self::SerializeStructVariant, Self::Error> {
                unimplemented!()
            }
        }
        impl serde::ser::SerializeStruct for &mut Names {
            type Ok = ();
            type Error = serde::de::value::Error;
            fn serialize_field<T: ?Sized + Serialize>(
                &mut self,
                key: &'static str,
                _: &T,
            ) -> Result<(), Self::Error> {
                self.0.push(key.to_string());
                Ok(())
            }
            fn end(self) -> Result<(), Self::Error> {
                Ok(())
            }
        }
        let mut names = Names(Vec::new());
        T::default().serialize(&mut names).unwrap();
        assert_eq!(names.0.len(), types.len(), "{:?}", names.0);
        types.iter().map(|t| t.to_string()).zip(names.0).collect()
    }

    #[test]
    fn the_rust_types_follow_the_idl() {
        let srv = |path: &str, half: usize| {
            let text = idl(path);
            let part = text.split("\n---\n").nth(half).unwrap().to_string();
            idl_fields(&part)
        };
        let mut checks: BTreeMap<&str, (Fields, Fields)> = BTreeMap::new();
        checks.insert(
            "Team",
            (
                idl_fields(&idl("msg/Team.msg")),
                rust_fields::<Team>(&[
                    "uint32",
                    "uint32",
                    "float64[]",
                    "uint32[]",
                    "string[]",
                    "string[]",
                ]),
            ),
        );
        checks.insert(
            "Demonstration",
            (
                idl_fields(&idl("msg/Demonstration.msg")),
                rust_fields::<Demonstration>(&[
                    "uint32",
                    "uint32",
                    "uint32",
                    "uint32[]",
                    "float64[]",
                    "uint32[]",
                ]),
            ),
        );
        checks.insert(
            "Model",
            (
                idl_fields(&idl("msg/Model.msg")),
                rust_fields::<Model>(&[
                    "uint64",
                    "uint64",
                    "string",
                    "string",
                    "uint32",
                    "uint32",
                    "float64[]",
                    "float64[]",
                    "string[]",
                    "string[]",
                    "string",
                    "string",
                ]),
            ),
        );
        checks.insert(
            "StatusReport",
            (
                idl_fields(&idl("msg/StatusReport.msg")),
                rust_fields::<StatusReport>(&[
                    "string", "string", "uint64", "uint64", "uint64", "string",
                ]),
            ),
        );
        checks.insert(
            "Allocate_Request",
            (
                srv("srv/Allocate.srv", 0),
                rust_fields::<AllocateRequest>(&[
                    "Team",
                    "bool",
                    "uint32[]",
                    "uint32",
                    "string",
                    "string",
                    "string",
                    "bool",
                    "uint64",
                    "uint32",
                    "float64[]",
                    "float64[]",
                ]),
            ),
        );
        checks.insert(
            "Allocate_Response",
            (
                srv("srv/Allocate.srv", 1),
                rust_fields::<AllocateResponse>(&[
                    "bool", "string", "string", "uint32", "uint32", "uint32[]", "float64",
                    "float64", "bool", "float64", "bool", "uint64", "uint32[]", "string", "uint64",
                ]),
            ),
        );
        checks.insert(
            "SubmitDemonstrations_Request",
            (
                srv("srv/SubmitDemonstrations.srv", 0),
                rust_fields::<SubmitDemonstrationsRequest>(&[
                    "string",
                    "uint64",
                    "Demonstration[]",
                ]),
            ),
        );
        checks.insert(
            "SubmitDemonstrations_Response",
            (
                srv("srv/SubmitDemonstrations.srv", 1),
                rust_fields::<SubmitDemonstrationsResponse>(&[
                    "bool", "string", "string", "uint64", "string[]", "uint64", "uint64", "bool",
                ]),
            ),
        );
        for (name, (idl, rust)) in checks {
            assert_eq!(idl, rust, "{name}: the IDL and the Rust type differ");
        }
    }

    #[test]
    fn the_cmake_list_names_every_interface_file() {
        let cmake = idl("CMakeLists.txt");
        for dir in ["msg", "srv"] {
            let root = concat!(env!("CARGO_MANIFEST_DIR"), "/muster_interfaces/");
            for entry in std::fs::read_dir(format!("{root}{dir}")).unwrap() {
                let file = entry.unwrap().file_name().into_string().unwrap();
                assert!(cmake.contains(&format!("\"{dir}/{file}\"")), "{dir}/{file}");
            }
        }
    }
}
