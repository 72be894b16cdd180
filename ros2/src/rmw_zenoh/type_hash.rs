//! REP-2016 type descriptions and `RIHS01` type hashes of the `muster_interfaces` types,
//! computed from the package's own `.msg` / `.srv` files (embedded at build time).
//!
//! rmw_zenoh puts a type's hash in every data key and liveliness token, so a peer with a
//! different definition of a type under the same name never matches. The hash is the one
//! rosidl writes into `share/muster_interfaces/{msg,srv}/*.json` (`type_hashes`):
//!
//! * a type's description is its name (`pkg/msg/Name`, `pkg/srv/Name`, `pkg/srv/Name_Request`
//!   …) and its fields in declaration order, each with a `type_id` (rosidl's
//!   `type_description_interfaces/msg/FieldType` numbering: UINT8 3, INT32 6, UINT32 7,
//!   INT64 8, UINT64 9, DOUBLE 11, BOOLEAN 15, STRING 17, nested type 1, …; plus 48 for a
//!   fixed array `T[N]`, 96 for a bounded sequence `T[<=N]`, 144 for a sequence `T[]`), the
//!   array or sequence `capacity` (0 for none), the `string_capacity` of a bounded string
//!   (0 for none) and the `nested_type_name` (empty for a primitive). Constants are not
//!   fields; default values are left out of the hash;
//! * a message with no field gets rosidl's placeholder `uint8 structure_needs_at_least_one_member`;
//! * a service `pkg/srv/S` is described by the fields `request_message`,
//!   `response_message` and `event_message` (nested `S_Request`, `S_Response`, `S_Event`);
//!   `S_Event` is `service_msgs/msg/ServiceEventInfo info`, `S_Request[<=1] request`,
//!   `S_Response[<=1] response`;
//! * the hashed text is the JSON object
//!   `{"type_description": <description>, "referenced_type_descriptions": [<every type it
//!   refers to, directly or not, sorted by type_name>]}` written as Python's `json.dumps`
//!   writes it with its default separators (`", "` and `": "`) and `ensure_ascii`; the hash
//!   is `RIHS01_` and the lowercase hex SHA-256 of that text.
//!
//! The types outside this package that services refer to (`service_msgs/msg/ServiceEventInfo`,
//! `builtin_interfaces/msg/Time`) are built in below, as rosidl describes them.
//!
//! The unit tests hold the six top-level hashes rosidl generated as golden values; with
//! `MUSTER_ROS2_ENV` set (a `ros2.env` in a venv holding a built `muster_interfaces`) they
//! also compare every `type_hashes` entry of rosidl's JSON files with these.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

/// The ROS 2 package of these types.
pub const PACKAGE: &str = "muster_interfaces";

/// The messages of the package (`msg/<name>.msg`).
pub const MESSAGES: [&str; 4] = ["Demonstration", "Model", "StatusReport", "Team"];

/// The services of the package (`srv/<name>.srv`).
pub const SERVICES: [&str; 2] = ["Allocate", "SubmitDemonstrations"];

/// The interface files, embedded: `(type name, text)`.
const MSG_FILES: [(&str, &str); 4] = [
    (
        "Demonstration",
        include_str!("../../muster_interfaces/msg/Demonstration.msg"),
    ),
    (
        "Model",
        include_str!("../../muster_interfaces/msg/Model.msg"),
    ),
    (
        "StatusReport",
        include_str!("../../muster_interfaces/msg/StatusReport.msg"),
    ),
    ("Team", include_str!("../../muster_interfaces/msg/Team.msg")),
];
const SRV_FILES: [(&str, &str); 2] = [
    (
        "Allocate",
        include_str!("../../muster_interfaces/srv/Allocate.srv"),
    ),
    (
        "SubmitDemonstrations",
        include_str!("../../muster_interfaces/srv/SubmitDemonstrations.srv"),
    ),
];

// rosidl's field type ids (type_description_interfaces/msg/FieldType).
const NESTED: u8 = 1;
const UINT8: u8 = 3;
const INT32: u8 = 6;
const UINT32: u8 = 7;
const INT64: u8 = 8;
const STRING: u8 = 17;
const BOUNDED_STRING: u8 = 21;
const BOUNDED_WSTRING: u8 = 22;
const ARRAY: u8 = 48;
const BOUNDED_SEQUENCE: u8 = 96;
const UNBOUNDED_SEQUENCE: u8 = 144;

/// One field of a type description.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

impl Field {
    fn new(name: &str, type_id: u8, capacity: u64, nested: &str) -> Self {
        Field {
            name: name.to_string(),
            type_id,
            capacity,
            string_capacity: 0,
            nested_type_name: nested.to_string(),
        }
    }
}

/// A type's own description: its full name and its fields.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Description {
    type_name: String,
    fields: Vec<Field>,
}

/// The id of a primitive `.msg` type (`char` is rosidl's alias of `uint8`, `byte` of `octet`).
fn primitive_id(name: &str) -> Option<u8> {
    Some(match name {
        "int8" => 2,
        "uint8" | "char" => UINT8,
        "int16" => 4,
        "uint16" => 5,
        "int32" => INT32,
        "uint32" => UINT32,
        "int64" => INT64,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => STRING,
        "wstring" => 18,
        _ => return None,
    })
}

/// A field of a `.msg` line's type (`uint32[]`, `string<=8[<=3]`, `Team`, `pkg/Type[4]`),
/// with nested names resolved against `package`.
fn parse_field(ty: &str, name: &str, package: &str) -> Field {
    let (base, array) = match ty.find('[') {
        Some(i) => (&ty[..i], Some(&ty[i + 1..ty.len() - 1])),
        None => (ty, None),
    };
    let mut field = Field::new(name, 0, 0, "");
    if let Some((s, cap)) = base.split_once("<=") {
        field.type_id = if s == "wstring" {
            BOUNDED_WSTRING
        } else {
            BOUNDED_STRING
        };
        field.string_capacity = cap.parse().expect("a bounded string's capacity");
    } else if let Some(id) = primitive_id(base) {
        field.type_id = id;
    } else {
        field.type_id = NESTED;
        field.nested_type_name = match base.split_once('/') {
            Some((pkg, t)) => format!("{pkg}/msg/{t}"),
            None => format!("{package}/msg/{base}"),
        };
    }
    match array {
        None => {}
        Some("") => field.type_id += UNBOUNDED_SEQUENCE,
        Some(n) => match n.strip_prefix("<=") {
            Some(n) => {
                field.type_id += BOUNDED_SEQUENCE;
                field.capacity = n.parse().expect("a bounded sequence's capacity");
            }
            None => {
                field.type_id += ARRAY;
                field.capacity = n.parse().expect("an array's size");
            }
        },
    }
    field
}

/// The fields of a `.msg` text (or one half of a `.srv`): comments, blank lines and
/// constants (`type NAME=value`) left out, default values ignored.
fn parse_fields(text: &str, package: &str) -> Vec<Field> {
    let mut fields: Vec<Field> = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let ty = it.next()?;
            let name = it.next()?;
            // A constant: `type NAME=value` or `type NAME = value`.
            if name.contains('=') || it.next().is_some_and(|t| t.starts_with('=')) {
                return None;
            }
            Some(parse_field(ty, name, package))
        })
        .collect();
    if fields.is_empty() {
        fields.push(Field::new(
            "structure_needs_at_least_one_member",
            UINT8,
            0,
            "",
        ));
    }
    fields
}

/// Every description the package's types need, by full type name.
fn descriptions() -> &'static BTreeMap<String, Description> {
    static ALL: OnceLock<BTreeMap<String, Description>> = OnceLock::new();
    ALL.get_or_init(|| {
        let mut all = BTreeMap::new();
        let mut add = |type_name: String, fields: Vec<Field>| {
            all.insert(type_name.clone(), Description { type_name, fields });
        };
        add(
            "builtin_interfaces/msg/Time".into(),
            vec![
                Field::new("sec", INT32, 0, ""),
                Field::new("nanosec", UINT32, 0, ""),
            ],
        );
        add(
            "service_msgs/msg/ServiceEventInfo".into(),
            vec![
                Field::new("event_type", UINT8, 0, ""),
                Field::new("stamp", NESTED, 0, "builtin_interfaces/msg/Time"),
                Field::new("client_gid", UINT8 + ARRAY, 16, ""),
                Field::new("sequence_number", INT64, 0, ""),
            ],
        );
        for (name, text) in MSG_FILES {
            add(format!("{PACKAGE}/msg/{name}"), parse_fields(text, PACKAGE));
        }
        for (name, text) in SRV_FILES {
            let (request, response) = split_srv(text);
            let srv = format!("{PACKAGE}/srv/{name}");
            let (req, res, event) = (
                format!("{srv}_Request"),
                format!("{srv}_Response"),
                format!("{srv}_Event"),
            );
            add(req.clone(), parse_fields(request, PACKAGE));
            add(res.clone(), parse_fields(response, PACKAGE));
            add(
                event.clone(),
                vec![
                    Field::new("info", NESTED, 0, "service_msgs/msg/ServiceEventInfo"),
                    Field::new("request", NESTED + BOUNDED_SEQUENCE, 1, &req),
                    Field::new("response", NESTED + BOUNDED_SEQUENCE, 1, &res),
                ],
            );
            add(
                srv,
                vec![
                    Field::new("request_message", NESTED, 0, &req),
                    Field::new("response_message", NESTED, 0, &res),
                    Field::new("event_message", NESTED, 0, &event),
                ],
            );
        }
        all
    })
}

/// The request and response halves of a `.srv` text (split at its `---` line).
fn split_srv(text: &str) -> (&str, &str) {
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        if line.trim() == "---" {
            return (&text[..at], &text[at + line.len()..]);
        }
        at += line.len();
    }
    panic!("a .srv file without its --- line");
}

/// `s` as a JSON string the way Python's `json.dumps(ensure_ascii=True)` writes it.
fn json_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            ' '..='~' => out.push(c),
            _ => {
                let mut units = [0u16; 2];
                for unit in c.encode_utf16(&mut units) {
                    let _ = write!(out, "\\u{unit:04x}");
                }
            }
        }
    }
    out.push('"');
}

/// `items` as a JSON list, each written by `item`, with Python's `", "` between them.
fn json_list<T>(
    out: &mut String,
    items: impl IntoIterator<Item = T>,
    mut item: impl FnMut(&mut String, T),
) {
    out.push('[');
    for (i, x) in items.into_iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        item(out, x);
    }
    out.push(']');
}

/// The members of a field's `type` object that are numbers, in rosidl's order (its last
/// member, `nested_type_name`, is a string).
fn field_type_numbers(f: &Field) -> [(&'static str, u64); 3] {
    [
        ("type_id", u64::from(f.type_id)),
        ("capacity", f.capacity),
        ("string_capacity", f.string_capacity),
    ]
}

/// A field as rosidl's JSON has it: `{"name": …, "type": {"type_id": …, "capacity": …,
/// "string_capacity": …, "nested_type_name": …}}`.
fn json_field(out: &mut String, f: &Field) {
    out.push_str("{\"name\": ");
    json_string(out, &f.name);
    out.push_str(", \"type\": {");
    for (key, value) in field_type_numbers(f) {
        let _ = write!(out, "\"{key}\": {value}, ");
    }
    out.push_str("\"nested_type_name\": ");
    json_string(out, &f.nested_type_name);
    out.push_str("}}");
}

/// A type's description as rosidl's JSON has it: `{"type_name": …, "fields": […]}`.
fn json_description(out: &mut String, d: &Description) {
    out.push_str("{\"type_name\": ");
    json_string(out, &d.type_name);
    out.push_str(", \"fields\": ");
    json_list(out, &d.fields, json_field);
    out.push('}');
}

/// The hashable REP-2016 text of a type (full name: `muster_interfaces/msg/Model`,
/// `muster_interfaces/srv/Allocate`, `muster_interfaces/srv/Allocate_Event`,
/// `builtin_interfaces/msg/Time`, …), or `None` for a type this package neither defines
/// nor refers to.
pub fn hashable_description(type_name: &str) -> Option<String> {
    let all = descriptions();
    let top = all.get(type_name)?;
    // Every type referred to, directly or not; a BTreeMap keeps them sorted by name.
    let mut referenced = BTreeMap::new();
    let mut todo: Vec<&str> = vec![type_name];
    while let Some(name) = todo.pop() {
        for f in &all.get(name)?.fields {
            let nested = f.nested_type_name.as_str();
            if !nested.is_empty() && !referenced.contains_key(nested) {
                referenced.insert(nested, all.get(nested)?);
                todo.push(nested);
            }
        }
    }
    let mut out = String::from("{\"type_description\": ");
    json_description(&mut out, top);
    out.push_str(", \"referenced_type_descriptions\": ");
    json_list(&mut out, referenced.values().copied(), json_description);
    out.push('}');
    Some(out)
}

/// The `RIHS01_<sha256 hex>` hash of a type by full name (see [`hashable_description`]).
pub fn type_hash(type_name: &str) -> Option<String> {
    let text = hashable_description(type_name)?;
    let digest = Sha256::digest(text.as_bytes());
    let mut out = String::from("RIHS01_");
    for b in digest {
        let _ = write!(out, "{b:02x}");
    }
    Some(out)
}

/// The hash of the message `muster_interfaces/msg/<name>` (`"Model"` → `RIHS01_…`).
///
/// # Panics
/// If `name` is not one of [`MESSAGES`].
pub fn message_hash(name: &str) -> String {
    assert!(MESSAGES.contains(&name), "no message {name} in {PACKAGE}");
    type_hash(&format!("{PACKAGE}/msg/{name}")).expect("a message of the package")
}

/// The hash of the service `muster_interfaces/srv/<name>` (`"Allocate"` → `RIHS01_…`), the
/// one rmw_zenoh puts in a service's keys.
///
/// # Panics
/// If `name` is not one of [`SERVICES`].
pub fn service_hash(name: &str) -> String {
    assert!(SERVICES.contains(&name), "no service {name} in {PACKAGE}");
    type_hash(&format!("{PACKAGE}/srv/{name}")).expect("a service of the package")
}

/// The DDS type name of a message (`"Model"` → `muster_interfaces::msg::dds_::Model_`), the
/// type part of rmw_zenoh's keys.
pub fn message_dds_type(name: &str) -> String {
    format!("{PACKAGE}::msg::dds_::{name}_")
}

/// The DDS type name rmw_zenoh uses for a service (`"Allocate"` →
/// `muster_interfaces::srv::dds_::Allocate_`: the response type's name without `Response_`).
pub fn service_dds_type(name: &str) -> String {
    format!("{PACKAGE}::srv::dds_::{name}_")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hashes rosidl (the PyPI ROS 2 wheels' rosidl_generator_type_description) wrote
    /// into share/muster_interfaces/{msg,srv}/*.json when building ros2/muster_interfaces.
    const GOLDEN: [(&str, &str); 6] = [
        (
            "muster_interfaces/srv/Allocate",
            "RIHS01_46352032e9bdbb87ea746e70c5e9d2317138fc25bbc38f007399edff04c2ec1a",
        ),
        (
            "muster_interfaces/srv/SubmitDemonstrations",
            "RIHS01_c7d666354151e336b15f044d68bc8ce4ae9971bb5ce5c2e7d7bedefbc42e4033",
        ),
        (
            "muster_interfaces/msg/Model",
            "RIHS01_cc685ad725cd9a330e0fc1d9c10cb3f8d72d2c6374c07eb549c473d71d10b651",
        ),
        (
            "muster_interfaces/msg/Team",
            "RIHS01_b736748eba52dd32dbed66789671af347ef85dd99f4524520ccda33e7a1a0760",
        ),
        (
            "muster_interfaces/msg/StatusReport",
            "RIHS01_752ba15e4531f30d85c882de211fd1a0b6ddca2d0a1f468a8a80fcc7a2f75887",
        ),
        (
            "muster_interfaces/msg/Demonstration",
            "RIHS01_68b2fc8a743d507a13de523f3aedffaa121ee3f27a749bd3322f235bb86833f1",
        ),
    ];

    #[test]
    fn hashes_match_rosidl() {
        for (type_name, hash) in GOLDEN {
            assert_eq!(type_hash(type_name).as_deref(), Some(hash), "{type_name}");
        }
        assert_eq!(service_hash("Allocate"), GOLDEN[0].1);
        assert_eq!(service_hash("SubmitDemonstrations"), GOLDEN[1].1);
        assert_eq!(message_hash("Model"), GOLDEN[2].1);
        assert_eq!(message_hash("Team"), GOLDEN[3].1);
        assert_eq!(message_hash("StatusReport"), GOLDEN[4].1);
        assert_eq!(message_hash("Demonstration"), GOLDEN[5].1);
    }

    #[test]
    fn referenced_hashes_match_rosidl() {
        // Also from rosidl's srv/Allocate.json.
        for (type_name, hash) in [
            (
                "builtin_interfaces/msg/Time",
                "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
            ),
            (
                "service_msgs/msg/ServiceEventInfo",
                "RIHS01_41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45",
            ),
            (
                "muster_interfaces/srv/Allocate_Request",
                "RIHS01_632eea862c275ec01b02459ddaa569b520adecd9c595953799f6e605991494fb",
            ),
            (
                "muster_interfaces/srv/Allocate_Response",
                "RIHS01_4d8b02463dfd461fcd3b0085c12c93a7e866e42331134a31de5ab162c0b270e6",
            ),
            (
                "muster_interfaces/srv/Allocate_Event",
                "RIHS01_f8e9858a286669bad883d62563a2243e3d6baadbee216099571f41981b137731",
            ),
        ] {
            assert_eq!(type_hash(type_name).as_deref(), Some(hash), "{type_name}");
        }
    }

    #[test]
    fn description_text_has_pythons_layout() {
        let text = hashable_description("builtin_interfaces/msg/Time").unwrap();
        assert_eq!(
            text,
            concat!(
                "{\"type_description\": {\"type_name\": \"builtin_interfaces/msg/Time\", ",
                "\"fields\": [{\"name\": \"sec\", \"type\": {\"type_id\": 6, \"capacity\": 0, ",
                "\"string_capacity\": 0, \"nested_type_name\": \"\"}}, {\"name\": \"nanosec\", ",
                "\"type\": {\"type_id\": 7, \"capacity\": 0, \"string_capacity\": 0, ",
                "\"nested_type_name\": \"\"}}]}, \"referenced_type_descriptions\": []}",
            )
        );
        // References are sorted by name, each once.
        let text = hashable_description("muster_interfaces/srv/Allocate").unwrap();
        let order: Vec<usize> = [
            "\"type_name\": \"builtin_interfaces/msg/Time\"",
            "\"type_name\": \"muster_interfaces/msg/Team\"",
            "\"type_name\": \"muster_interfaces/srv/Allocate_Event\"",
            "\"type_name\": \"muster_interfaces/srv/Allocate_Request\"",
            "\"type_name\": \"muster_interfaces/srv/Allocate_Response\"",
            "\"type_name\": \"service_msgs/msg/ServiceEventInfo\"",
        ]
        .iter()
        .map(|s| {
            assert_eq!(text.matches(s).count(), 1, "{s}");
            text.find(s).unwrap()
        })
        .collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{order:?}");
    }

    #[test]
    fn field_types_follow_rosidl() {
        let f = |ty: &str| parse_field(ty, "f", PACKAGE);
        assert_eq!(f("float64[]").type_id, 155);
        assert_eq!(f("uint32[]").type_id, 151);
        assert_eq!(f("string[]").type_id, 161);
        assert_eq!((f("uint8[16]").type_id, f("uint8[16]").capacity), (51, 16));
        assert_eq!(
            (f("int32[<=3]").type_id, f("int32[<=3]").capacity),
            (102, 3)
        );
        let d = f("Demonstration[]");
        assert_eq!(
            (d.type_id, d.nested_type_name.as_str()),
            (145, "muster_interfaces/msg/Demonstration")
        );
        let t = f("builtin_interfaces/Time");
        assert_eq!(
            (t.type_id, t.nested_type_name.as_str()),
            (1, "builtin_interfaces/msg/Time")
        );
        let s = f("string<=8");
        assert_eq!((s.type_id, s.string_capacity), (21, 8));
        // Constants and comments are not fields; an empty message gets the placeholder.
        let fields = parse_fields("string A=a\nint32 B = 2 # c\n# x\nbool ok  # y\n", PACKAGE);
        assert_eq!(fields, vec![Field::new("ok", 15, 0, "")]);
        assert_eq!(
            parse_fields("# nothing\n", PACKAGE)[0].name,
            "structure_needs_at_least_one_member"
        );
    }

    #[test]
    fn dds_type_names() {
        assert_eq!(
            service_dds_type("Allocate"),
            "muster_interfaces::srv::dds_::Allocate_"
        );
        assert_eq!(
            message_dds_type("Model"),
            "muster_interfaces::msg::dds_::Model_"
        );
        assert_eq!(type_hash("muster_interfaces/msg/Nope"), None);
    }

    #[test]
    fn json_strings_escape_as_python_does() {
        let mut out = String::new();
        json_string(&mut out, "a\"b\\c\nd\u{e9}\u{1f600}\u{1}");
        assert_eq!(out, "\"a\\\"b\\\\c\\nd\\u00e9\\ud83d\\ude00\\u0001\"");
    }

    /// With `MUSTER_ROS2_ENV` (a `ros2.env` whose directory is a venv holding a built
    /// `muster_interfaces`), every hash rosidl wrote for a `muster_interfaces` type must be ours.
    #[test]
    fn hashes_match_the_generated_json_files() {
        let Ok(env) = std::env::var("MUSTER_ROS2_ENV") else {
            eprintln!("MUSTER_ROS2_ENV not set: the generated JSON files are not compared");
            return;
        };
        let venv = std::path::Path::new(&env)
            .parent()
            .expect("the venv of MUSTER_ROS2_ENV");
        let share = venv.join("muster_interfaces/share/muster_interfaces");
        let mut checked = 0;
        for dir in ["msg", "srv"] {
            let entries = std::fs::read_dir(share.join(dir))
                .unwrap_or_else(|e| panic!("{}: {e}", share.join(dir).display()));
            for entry in entries {
                let path = entry.unwrap().path();
                if path.extension().and_then(|e| e.to_str()) != Some("json") {
                    continue;
                }
                let json: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
                for entry in json["type_hashes"].as_array().expect("type_hashes") {
                    let name = entry["type_name"].as_str().unwrap();
                    if !name.starts_with("muster_interfaces/") {
                        continue;
                    }
                    let hash = entry["hash_string"].as_str().unwrap();
                    assert_eq!(
                        type_hash(name).as_deref(),
                        Some(hash),
                        "{name} in {}",
                        path.display()
                    );
                    checked += 1;
                }
            }
        }
        // 4 messages; 2 services with their request, response and event, and what they nest.
        assert!(
            checked >= 4 + 2 * 4,
            "only {checked} hashes found under {}",
            share.display()
        );
    }
}
