//! One demonstration from JSON text (`Demonstration::from_json`, the JSON Lines record),
//! and the `DemonstrationDoc` → `Demonstration` validation it goes through.
//!
//! Input: the text (any bytes; non-UTF-8 inputs go through the byte decoder only).
//! Checks, beyond "no panic": `from_json`, `serde_json::from_slice` and the two-step
//! `DemonstrationDoc` + `try_from` agree; a valid demonstration re-serializes to a valid
//! one of the same shape, with the same counts.
#![no_main]

use libfuzzer_sys::fuzz_target;
use muster::demo::DemonstrationDoc;
use muster::Demonstration;

fuzz_target!(|data: &[u8]| {
    let from_slice = serde_json::from_slice::<Demonstration>(data);
    let two_step = serde_json::from_slice::<DemonstrationDoc>(data)
        .map_err(|e| e.to_string())
        .and_then(|doc| Demonstration::try_from(doc).map_err(|e| e.to_string()));
    assert_eq!(
        from_slice.is_ok(),
        two_step.is_ok(),
        "{from_slice:?} vs {two_step:?}"
    );
    if let Ok(text) = std::str::from_utf8(data) {
        let d = Demonstration::from_json(text);
        assert_eq!(d.is_ok(), from_slice.is_ok());
    }
    let Ok(d) = from_slice else {
        return;
    };
    assert_eq!(Ok(&d), two_step.as_ref());
    assert!(d.tasks() > 0 && d.species() > 0 && d.traits() > 0);
    assert_eq!(d.x().ncols(), d.species());
    if let Some(a) = d.available() {
        assert_eq!(a.len(), d.species());
    }
    let text = serde_json::to_string(&d).expect("a demonstration serializes");
    let again = Demonstration::from_json(&text)
        .unwrap_or_else(|e| panic!("valid demonstration fails to re-parse: {e}\n{text}"));
    assert_eq!(again.x(), d.x());
    assert_eq!(again.available(), d.available());
    assert_eq!(again.q().shape(), d.q().shape());
    let y = d.aggregation();
    assert_eq!(y.shape(), (d.tasks(), d.traits()));
});
