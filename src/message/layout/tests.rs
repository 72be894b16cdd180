use super::*;
use crate::demo::Demonstration;
use crate::infer::Accumulator;
use nalgebra::DMatrix;

/// Two demonstrations of 2 tasks and 2 traits: S = 2 and S = 1.
fn demos() -> [Demonstration; 2] {
    [
        Demonstration::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]),
            DMatrix::from_row_slice(2, 2, &[1, 0, 2, 1]),
            None,
        )
        .unwrap(),
        Demonstration::new(
            DMatrix::from_row_slice(1, 2, &[0.5, 8.0]),
            DMatrix::from_row_slice(2, 1, &[3, 1]),
            None,
        )
        .unwrap(),
    ]
}

/// [`demos`] as a flat batch.
fn batch() -> Batch {
    let mut b = Batch::new(2, 2);
    for d in &demos() {
        b.push(d).unwrap();
    }
    b
}

const ORIGIN: Origin = Origin {
    producer: 7,
    seq: 42,
};

/// An 8-byte aligned copy of a frame (as an iceoryx2 sample of alignment 8 holds it).
fn aligned(bytes: &[u8]) -> Vec<u64> {
    let mut words = vec![0u64; bytes.len().div_ceil(8)];
    bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
    words
}

#[test]
fn frame_by_hand() {
    // Header 40 bytes; species 2 × u32 = 8 → Q at 48; Q 3 rows × 2 × 8 = 48 → X at 96;
    // X 2 tasks × 3 rows × 4 = 24 → 120, a multiple of 8.
    let b = batch();
    assert_eq!(demo_batch_len(&b), 120);
    let f = encode_demo_batch(ORIGIN, &b);
    assert_eq!(f.len(), 120);
    assert_eq!(read_u32(&f, 0), DEMO_BATCH_MAGIC);
    assert_eq!(&f[0..4], &DEMO_BATCH_MAGIC.to_ne_bytes());
    assert_eq!((read_u64(&f, 8), read_u64(&f, 16)), (7, 42));
    assert_eq!(
        (
            read_u32(&f, 24),
            read_u32(&f, 28),
            read_u32(&f, 32),
            read_u32(&f, 36)
        ),
        (2, 2, 2, 3)
    );
    assert_eq!((read_u32(&f, 40), read_u32(&f, 44)), (2, 1));
    let q: Vec<f64> = (0..6)
        .map(|i| f64::from_ne_bytes(f[48 + 8 * i..56 + 8 * i].try_into().unwrap()))
        .collect();
    assert_eq!(q, [1.0, 2.0, 3.0, 4.0, 0.5, 8.0]);
    let x: Vec<u32> = (0..6).map(|i| read_u32(&f, 96 + 4 * i)).collect();
    assert_eq!(x, [1, 0, 2, 1, 3, 1]);
}

#[test]
fn golden_frame_is_read_and_rewritten_byte_for_byte() {
    // tests/golden/layout/demo_batch_v1.bin: the frame of `batch()` on a little-endian
    // host. A change of layout fails here (rebless by writing `encode_demo_batch`'s
    // output there, with a new layout version).
    let golden = include_bytes!("../../../tests/golden/layout/demo_batch_v1.bin");
    if cfg!(target_endian = "little") {
        assert_eq!(&encode_demo_batch(ORIGIN, &batch())[..], &golden[..]);
        let words = aligned(golden);
        let bytes = &bytemuck::cast_slice::<u64, u8>(&words)[..golden.len()];
        let v = BatchView::parse(bytes).unwrap();
        assert!(v.in_place());
        assert_eq!(v.origin, ORIGIN);
        assert_eq!(v.parts(), batch().parts());
    }
}

#[test]
fn the_accumulator_reads_a_view_as_the_flat_batch() {
    let b = batch();
    let f = aligned(&encode_demo_batch(ORIGIN, &b));
    let bytes = &bytemuck::cast_slice::<u64, u8>(&f)[..demo_batch_len(&b)];
    let view = BatchView::parse(bytes).unwrap();
    assert!(view.in_place());
    let (mut a, mut c) = (Accumulator::new(), Accumulator::new());
    a.add_view(&view).unwrap();
    c.add_flat(&b).unwrap();
    assert_eq!(a.statistics(), c.statistics());
    // Misaligned: the same answer from a copy.
    let mut shifted = vec![0u8; bytes.len() + 1];
    shifted[1..].copy_from_slice(bytes);
    let v2 = BatchView::parse(&shifted[1..]).unwrap();
    assert!(!v2.in_place());
    assert_eq!(v2.parts(), b.parts());
}

/// A frame of `batch()` changed by `f`, parsed.
fn parse_changed(f: impl FnOnce(&mut Vec<u8>)) -> Result<()> {
    let mut bytes = encode_demo_batch(ORIGIN, &batch());
    f(&mut bytes);
    BatchView::parse(&bytes).map(|_| ())
}

fn message(r: Result<()>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn bad_frames_are_refused_with_what_is_wrong() {
    assert!(message(parse_changed(|b| b.truncate(30))).contains("shorter than its 40-byte header"));
    assert!(
        message(parse_changed(|b| b.truncate(100))).contains("has 100 bytes, its header says 120")
    );
    assert!(message(parse_changed(|b| b.push(0))).contains("has 121 bytes"));
    assert!(message(parse_changed(|b| b[0] ^= 0xff)).contains("not a demonstration batch frame"));
    assert!(message(parse_changed(
        |b| b[4..6].copy_from_slice(&9u16.to_ne_bytes())
    ))
    .contains("layout version 9 is not supported"));
    assert!(message(parse_changed(|b| b[6] = 1)).contains("flags"));
    assert!(message(parse_changed(
        |b| b[24..28].copy_from_slice(&0u32.to_ne_bytes())
    ))
    .contains("at least one task"));
    // Species counts that do not add up (2 + 2 ≠ 3 rows) or a demonstration of none.
    assert!(message(parse_changed(
        |b| b[44..48].copy_from_slice(&2u32.to_ne_bytes())
    ))
    .contains("add up to 4"));
    // Dimensions whose product overflows, or is merely far more than the frame holds.
    assert!(message(parse_changed(|b| {
        b[28..32].copy_from_slice(&u32::MAX.to_ne_bytes());
        b[36..40].copy_from_slice(&u32::MAX.to_ne_bytes());
    }))
    .contains("dimensions overflow"));
    assert!(message(parse_changed(
        |b| b[32..36].copy_from_slice(&1_000_000u32.to_ne_bytes())
    ))
    .contains("its header says"));
}

#[test]
fn bad_values_are_refused_before_anything_is_applied() {
    let q_at = |k: usize, v: f64| {
        move |b: &mut Vec<u8>| b[48 + 8 * k..56 + 8 * k].copy_from_slice(&v.to_ne_bytes())
    };
    let e = message(parse_changed(q_at(5, f64::NAN)));
    assert!(e.contains("demonstration 1: q[0][1] = NaN"), "{e}");
    let e = message(parse_changed(q_at(1, -2.0)));
    assert!(e.contains("demonstration 0: q[0][1] = -2"), "{e}");
    let e = message(parse_changed(q_at(0, 1e200)));
    assert!(e.contains("over the largest trait value"), "{e}");
    // Y = 3 · 8e149 = 2.4e150 overflows (q within MAX_VALUE).
    let e = message(parse_changed(q_at(5, 8e149)));
    assert!(
        e.contains("demonstration 1: the trait aggregation Y = XQ overflows at task 0, trait 1"),
        "{e}"
    );
    // The accumulator never saw any of them: a good frame after them is applied alone.
    let mut a = Accumulator::new();
    let good = encode_demo_batch(ORIGIN, &batch());
    a.add_view(&BatchView::parse(&good).unwrap()).unwrap();
    assert_eq!(a.statistics().unwrap().demonstrations, 2);
}

#[test]
fn the_buffer_must_hold_the_frame() {
    let mut small = vec![0u8; 100];
    let e = write_demo_batch(ORIGIN, &batch(), &mut small).unwrap_err();
    assert!(e.to_string().contains("needs 120 bytes"), "{e}");
}

/// The writer pushing demonstrations one by one (from nalgebra's column-major matrices)
/// writes the same bytes as the frame of the flat batch, and the view gives them back.
#[test]
fn the_writer_pushes_demonstrations_in_place() {
    let b = batch();
    let expected = encode_demo_batch(ORIGIN, &b);
    let demos = demos();
    let species = [2u32, 1];
    let len = BatchWriter::frame_len(2, 2, &species).unwrap();
    assert_eq!(len, 120);
    // A dirty buffer, longer than the frame: padding is still written as 0.
    let mut buf = vec![0xAAu8; len + 16];
    let mut w = BatchWriter::new(&mut buf, ORIGIN, 2, 2, &species).unwrap();
    for d in &demos {
        w.push(d).unwrap();
    }
    assert_eq!(w.finish().unwrap(), len);
    assert_eq!(&buf[..len], &expected[..]);
    let words = aligned(&buf[..len]);
    let view = BatchView::parse(&bytemuck::cast_slice::<u64, u8>(&words)[..len]).unwrap();
    assert!(view.in_place());
    let back = view.demonstrations().unwrap();
    assert_eq!(back.len(), 2);
    for (a, d) in back.iter().zip(&demos) {
        assert_eq!((a.q(), a.x()), (d.q(), d.x()));
    }
}

#[test]
fn the_writer_refuses_what_does_not_fit_its_header() {
    let species = [2u32];
    let mut buf = vec![0u8; BatchWriter::frame_len(2, 2, &species).unwrap()];
    let short = BatchWriter::new(&mut buf[..40], ORIGIN, 2, 2, &species).unwrap_err();
    assert!(short.to_string().contains("needs"), "{short}");
    assert!(BatchWriter::new(&mut buf, ORIGIN, 2, 2, &[0]).is_err());
    assert!(BatchWriter::new(&mut buf, ORIGIN, 0, 2, &species).is_err());
    let mut w = BatchWriter::new(&mut buf, ORIGIN, 2, 2, &species).unwrap();
    // S_i = 2: Q needs 4 values and X 4.
    let e = w.push_rows(&[1.0, 2.0], &[1, 1, 1, 1]).unwrap_err();
    assert!(matches!(e, Error::Dimension(_)), "{e}");
    let one = Demonstration::new(
        DMatrix::from_row_slice(1, 2, &[0.5, 8.0]),
        DMatrix::from_row_slice(2, 1, &[3, 1]),
        None,
    )
    .unwrap();
    assert!(matches!(w.push(&one), Err(Error::Dimension(_))));
    w.push_rows(&[1.0, 2.0, 3.0, 4.0], &[1, 0, 2, 1]).unwrap();
    assert!(w.push_rows(&[1.0, 2.0, 3.0, 4.0], &[1, 0, 2, 1]).is_err());
    let w = BatchWriter::new(&mut buf, ORIGIN, 2, 2, &species).unwrap();
    let e = w.finish().unwrap_err();
    assert!(e.to_string().contains("0 written"), "{e}");
}

/// The batch-wide bound may fail where every demonstration is fine (a large Q in one, a
/// large X in another): then each is checked alone and the batch is accepted.
#[test]
fn a_failed_batch_bound_falls_back_to_each_demonstration() {
    let big_q = Demonstration::new(
        DMatrix::from_row_slice(1, 1, &[1e141]),
        DMatrix::from_row_slice(1, 1, &[1]),
        None,
    )
    .unwrap();
    let big_x = Demonstration::new(
        DMatrix::from_row_slice(2, 1, &[1.0, 1.0]),
        DMatrix::from_row_slice(1, 2, &[4_000_000_000, 1]),
        None,
    )
    .unwrap();
    let mut b = Batch::new(1, 1);
    b.push(&big_q).unwrap();
    b.push(&big_x).unwrap();
    // The bound: max S 2 · max X 4e9 · max Q 1e141 = 8e150 > MAX_VALUE.
    let f = encode_demo_batch(ORIGIN, &b);
    let view = BatchView::parse(&f).unwrap();
    assert_eq!(view.len(), 2);
}

/// The lane-wise range check used on every batch: each position of a 20-value array (two
/// full chunks of eight and a remainder of four) is tried with NaN, ±∞, a negative value
/// and one over `MAX_VALUE`; the largest value is found wherever it is.
#[test]
fn the_range_check_finds_a_bad_value_in_any_lane() {
    use crate::demo::MAX_VALUE;
    let base: Vec<f64> = (0..20).map(|k| k as f64 * 0.5).collect();
    assert_eq!(q_range(&base), (true, 9.5));
    assert_eq!(q_range(&[]), (true, 0.0));
    assert_eq!(q_range(&[0.0, MAX_VALUE]), (true, MAX_VALUE));
    for at in 0..base.len() {
        for bad in [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -1e-300,
            2.0 * MAX_VALUE,
        ] {
            let mut q = base.clone();
            q[at] = bad;
            assert!(!q_range(&q).0, "{bad} at {at} passed");
        }
        let mut q = base.clone();
        q[at] = 100.0;
        assert_eq!(q_range(&q), (true, 100.0), "largest at {at}");
    }
}
