//! Preference inference against hand-computed values and an independent two-pass computation.
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use muster::infer::{weight, Accumulator, Method, WeightParams};
use muster::{Demonstration, Model};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn demo(q: &[&[f64]], x: &[&[u32]]) -> Demonstration {
    let q = DMatrix::from_fn(q.len(), q[0].len(), |i, j| q[i][j]);
    let x = DMatrix::from_fn(x.len(), x[0].len(), |i, j| x[i][j]);
    Demonstration::new(q, x, None).unwrap()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300)
}

/// Two demonstrations, one task, teams of 2 and 1 species, 3 traits (the third always 0).
///
/// Demo 1: q = [[1,0,0],[3,2,0]], x = [[1,1]] → Y = [4, 2, 0].
/// Demo 2: q = [[2,0,0]],         x = [[3]]   → Y = [6, 0, 0].
/// Y, trait 0: {4, 6} mean 5, population σ 1 → CV_obs 0.2.
/// Y, trait 1: {2, 0} mean 1, σ 1 → CV_obs 1.0.
/// Y, trait 2: all 0 → undefined.
/// Stacked rows, trait 0: {1, 3, 2} mean 2, σ² = 2/3 → CV_div = √(2/3)/2 = 0.408248…
/// Stacked rows, trait 1: {0, 2, 0} mean 2/3, σ² = 8/9 → CV_div = √2 = 1.414… (clipped to 1).
/// W[0][0] = 0.408248…/2 · cos(2·0.2 + 0.5) + 0.5 = 0.626886…
/// W[0][1] = 1/2 · cos(2·1 + 0.5) + 0.5 = 0.099428…
/// W[0][2] = c = 0.5.
#[test]
fn hand_computed_tiny_case() {
    let d1 = demo(&[&[1.0, 0.0, 0.0], &[3.0, 2.0, 0.0]], &[&[1, 1]]);
    let d2 = demo(&[&[2.0, 0.0, 0.0]], &[&[3]]);
    let mut acc = Accumulator::new();
    acc.add(&d1).unwrap();
    acc.add(&d2).unwrap();
    let st = acc.statistics().unwrap();
    assert_eq!(st.demonstrations, 2);
    assert_eq!(st.y_star, vec![vec![5.0, 1.0, 0.0]]);
    assert!(close(st.cv_obs[0][0].unwrap(), 0.2, 1e-12));
    assert!(close(st.cv_obs[0][1].unwrap(), 1.0, 1e-12));
    assert_eq!(st.cv_obs[0][2], None);
    assert!(close(
        st.cv_div[0].unwrap(),
        (2.0f64 / 3.0).sqrt() / 2.0,
        1e-12
    ));
    assert!(close(st.cv_div[1].unwrap(), 2.0f64.sqrt(), 1e-12));
    assert_eq!(st.cv_div[2], None);

    // The paper's formula on raw CVs.
    let paper = WeightParams::paper();
    let w = st.weights(Method::Preference, &paper);
    assert!(close(w[0][0], 0.626_886_0, 1e-6), "{}", w[0][0]);
    assert!(close(w[0][1], 0.099_428_1, 1e-6), "{}", w[0][1]);
    assert_eq!(w[0][2], 0.5);

    // Baselines.
    let w = st.weights(Method::NoPreference, &paper);
    assert_eq!(w, vec![vec![1.0; 3]]);
    let w = st.weights(Method::NoInherentDiversity, &paper);
    assert!(close(w[0][0], 0.25 * 0.9f64.cos() + 0.5, 1e-12));
    assert!(close(w[0][1], 0.25 * 2.5f64.cos() + 0.5, 1e-12));
    assert_eq!(w[0][2], 0.5);

    // The scaled formula (the default): n = CV_div / max = [0.408248/1.414214, 1, –]
    // = [0.288675, 1, –]; o = CV_obs / max over the task = [0.2, 1, –]; β = 0:
    // raw w = [0.288675/2·cos 0.4 + 0.5, 1/2·cos 2 + 0.5, 0.5] = [0.632944, 0.291927, 0.5],
    // sum 1.424870, normalised [0.444211, 0.204879, 0.350909].
    let scaled = WeightParams::default();
    assert_eq!(scaled, WeightParams::scaled());
    let w = st.weights(Method::Preference, &scaled);
    for (got, want) in w[0].iter().zip([0.444_211_5, 0.204_879_4, 0.350_909_1]) {
        assert!(close(*got, want, 1e-6), "{got} vs {want}");
    }
    assert!(close(w[0].iter().sum::<f64>(), 1.0, 1e-12));
    let raw = st.weights(
        Method::Preference,
        &WeightParams {
            normalize: false,
            ..scaled
        },
    );
    for (got, want) in raw[0].iter().zip([0.632_943_7, 0.291_926_6, 0.5]) {
        assert!(close(*got, want, 1e-6), "{got} vs {want}");
    }
    // No inherent diversity: n = 0.5 for every trait, then normalised:
    // [0.25·cos 0.4 + 0.5, 0.25·cos 2 + 0.5, 0.5] / sum = [0.449055, 0.243486, 0.307460].
    let w = st.weights(Method::NoInherentDiversity, &scaled);
    for (got, want) in w[0].iter().zip([0.449_054_5, 0.243_485_6, 0.307_459_9]) {
        assert!(close(*got, want, 1e-6), "{got} vs {want}");
    }
    assert_eq!(
        st.weights(Method::NoPreference, &scaled),
        vec![vec![1.0; 3]]
    );

    // The model document carries the same numbers.
    let model = Model::from_statistics(&st, WeightParams::default(), 1);
    let json = serde_json::to_value(&model).unwrap();
    assert_eq!(json["format"], "muster.model/3");
    assert_eq!(json["cv_obs"][0][2], serde_json::Value::Null);
    assert_eq!(json["cv_div"][2], serde_json::Value::Null);
    let back = Model::from_json(&model.to_json_pretty()).unwrap();
    assert_eq!(back, model);
}

#[test]
fn weight_function_clips_and_handles_undefined() {
    let p = WeightParams::paper();
    // CVs above 1 are clipped to 1, below 0 cannot occur but clip to 0.
    assert_eq!(
        weight(Some(3.0), Some(7.0), &p),
        weight(Some(1.0), Some(1.0), &p)
    );
    assert_eq!(weight(Some(0.0), Some(0.0), &p), 0.5);
    assert!(close(
        weight(Some(0.0), Some(1.0), &p),
        0.5 * 0.5f64.cos() + 0.5,
        1e-15
    ));
    assert_eq!(weight(None, Some(0.3), &p), 0.5);
    assert_eq!(weight(Some(0.3), None, &p), 0.5);
    let p = WeightParams {
        alpha: 1.0,
        beta: 0.0,
        tau: 1.0,
        c: 0.0,
        ..WeightParams::paper()
    };
    assert!(close(
        weight(Some(0.5), Some(0.5), &p),
        0.5 * 0.5f64.cos(),
        1e-15
    ));
}

fn random_demos(
    rng: &mut StdRng,
    n: usize,
    m: usize,
    u: usize,
    base: f64,
    spread: f64,
) -> Vec<Demonstration> {
    (0..n)
        .map(|_| {
            let s = rng.random_range(1..=4);
            let q = DMatrix::from_fn(s, u, |_, _| base + spread * rng.random::<f64>());
            let x = DMatrix::from_fn(m, s, |_, _| rng.random_range(1..5u32));
            Demonstration::new(q, x, None).unwrap()
        })
        .collect()
}

/// Independent two-pass reference: means first, then squared deviations.
fn two_pass(demos: &[Demonstration]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>) {
    let (m, u) = (demos[0].tasks(), demos[0].traits());
    let ys: Vec<DMatrix<f64>> = demos.iter().map(|d| d.aggregation()).collect();
    let n = ys.len() as f64;
    let mut mean = vec![vec![0.0; u]; m];
    let mut cv = vec![vec![0.0; u]; m];
    for i in 0..m {
        for j in 0..u {
            let mu = ys.iter().map(|y| y[(i, j)]).sum::<f64>() / n;
            let var = ys.iter().map(|y| (y[(i, j)] - mu).powi(2)).sum::<f64>() / n;
            mean[i][j] = mu;
            cv[i][j] = var.sqrt() / mu;
        }
    }
    let rows: Vec<Vec<f64>> = demos
        .iter()
        .flat_map(|d| {
            (0..d.species()).map(move |s| (0..u).map(|j| d.q()[(s, j)]).collect::<Vec<_>>())
        })
        .collect();
    let r = rows.len() as f64;
    let cv_div = (0..u)
        .map(|j| {
            let mu = rows.iter().map(|q| q[j]).sum::<f64>() / r;
            let var = rows.iter().map(|q| (q[j] - mu).powi(2)).sum::<f64>() / r;
            var.sqrt() / mu
        })
        .collect();
    (mean, cv, cv_div)
}

fn assert_matches_two_pass(acc: &Accumulator, demos: &[Demonstration], rel: f64) {
    let st = acc.statistics().unwrap();
    let (mean, cv, cv_div) = two_pass(demos);
    for i in 0..mean.len() {
        for j in 0..mean[0].len() {
            assert!(
                close(st.y_star[i][j], mean[i][j], rel),
                "mean {i},{j}: {} vs {}",
                st.y_star[i][j],
                mean[i][j]
            );
            let c = st.cv_obs[i][j].unwrap();
            assert!(
                close(c, cv[i][j], rel),
                "cv_obs {i},{j}: {c} vs {}",
                cv[i][j]
            );
        }
    }
    for j in 0..cv_div.len() {
        let c = st.cv_div[j].unwrap();
        assert!(close(c, cv_div[j], rel), "cv_div {j}: {c} vs {}", cv_div[j]);
    }
}

#[test]
fn streaming_equals_two_pass_on_random_data() {
    let mut rng = StdRng::seed_from_u64(7);
    for &(m, u) in &[(1, 1), (3, 3), (4, 37), (10, 5)] {
        let demos = random_demos(&mut rng, 500, m, u, 1.0, 20.0);
        let mut acc = Accumulator::new();
        for d in &demos {
            acc.add(d).unwrap();
        }
        assert_matches_two_pass(&acc, &demos, 1e-9);
    }
}

#[test]
fn streaming_is_stable_for_large_means_and_small_spreads() {
    // Means around 1e6, spreads around 1: a naive Σx² − (Σx)²/n loses every digit here.
    let mut rng = StdRng::seed_from_u64(11);
    let demos = random_demos(&mut rng, 2000, 3, 3, 1.0e6, 1.0);
    let mut acc = Accumulator::new();
    acc.add_batch(&demos).unwrap();
    assert_matches_two_pass(&acc, &demos, 1e-9);
}

#[test]
fn chan_merge_of_shards_equals_one_pass() {
    let mut rng = StdRng::seed_from_u64(3);
    let demos = random_demos(&mut rng, 900, 3, 4, 1.0e5, 3.0);
    let mut shards: Vec<Accumulator> = demos
        .chunks(250)
        .map(|c| {
            let mut a = Accumulator::new();
            a.add_batch(c).unwrap();
            a
        })
        .collect();
    let mut total = shards.remove(0);
    for s in &shards {
        total.merge(s).unwrap();
    }
    assert_eq!(total.demonstrations(), 900);
    assert_matches_two_pass(&total, &demos, 1e-9);
    // Merging into an empty accumulator copies.
    let mut empty = Accumulator::new();
    empty.merge(&total).unwrap();
    assert_eq!(empty, total);
}

#[test]
fn shape_mismatch_is_an_error_and_changes_nothing() {
    let mut acc = Accumulator::new();
    acc.add(&demo(&[&[1.0, 2.0]], &[&[1], &[2]])).unwrap();
    let before = acc.clone();
    let bad_u = demo(&[&[1.0, 2.0, 3.0]], &[&[1], &[2]]);
    let e = acc.add(&bad_u).unwrap_err();
    assert_eq!(e.kind(), "dimension_mismatch");
    assert!(
        e.to_string().contains("expected 2 tasks and 2 traits"),
        "{e}"
    );
    let good = demo(&[&[1.0, 2.0]], &[&[1], &[2]]);
    let e = acc.add_batch(&[good.clone(), bad_u]).unwrap_err();
    assert!(e.to_string().starts_with("item 1:"), "{e}");
    assert_eq!(acc, before);
}

#[test]
fn forgetting_matches_exponentially_weighted_statistics() {
    let mut rng = StdRng::seed_from_u64(5);
    let demos = random_demos(&mut rng, 300, 2, 3, 5.0, 10.0);
    let h = 40.0;
    let mut acc = Accumulator::with_half_life(h).unwrap();
    acc.add_batch(&demos).unwrap();
    assert!(close(acc.half_life().unwrap(), h, 1e-12));
    let st = acc.statistics().unwrap();

    // Direct weighted computation: demo i (0-based, of n) has weight 0.5^((n-1-i)/h).
    let n = demos.len();
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5f64.powf((n - 1 - i) as f64 / h))
        .collect();
    let ys: Vec<DMatrix<f64>> = demos.iter().map(|d| d.aggregation()).collect();
    let wsum: f64 = w.iter().sum();
    for i in 0..2 {
        for j in 0..3 {
            let mu = ys.iter().zip(&w).map(|(y, w)| w * y[(i, j)]).sum::<f64>() / wsum;
            let var = ys
                .iter()
                .zip(&w)
                .map(|(y, w)| w * (y[(i, j)] - mu).powi(2))
                .sum::<f64>()
                / wsum;
            assert!(close(st.y_star[i][j], mu, 1e-9));
            assert!(close(st.cv_obs[i][j].unwrap(), var.sqrt() / mu, 1e-9));
        }
    }
    for j in 0..3 {
        let (mut sw, mut sx) = (0.0, 0.0);
        for (d, &wi) in demos.iter().zip(&w) {
            for s in 0..d.species() {
                sw += wi;
                sx += wi * d.q()[(s, j)];
            }
        }
        let mu = sx / sw;
        let mut sv = 0.0;
        for (d, &wi) in demos.iter().zip(&w) {
            for s in 0..d.species() {
                sv += wi * (d.q()[(s, j)] - mu).powi(2);
            }
        }
        assert!(close(st.cv_div[j].unwrap(), (sv / sw).sqrt() / mu, 1e-9));
    }

    // Forgetting follows a drifting expert: recent demonstrations dominate the target.
    let mut plain = Accumulator::new();
    let mut forget = Accumulator::with_half_life(10.0).unwrap();
    for k in 0..200u32 {
        let x = if k < 100 { 1 } else { 5 };
        let d = demo(&[&[1.0]], &[&[x]]);
        plain.add(&d).unwrap();
        forget.add(&d).unwrap();
    }
    assert!(close(plain.statistics().unwrap().y_star[0][0], 3.0, 1e-12));
    assert!(forget.statistics().unwrap().y_star[0][0] > 4.99);
    assert!(Accumulator::with_half_life(0.0).is_err());
    assert!(Accumulator::with_half_life(f64::NAN).is_err());
}

#[test]
fn flat_batches_equal_two_pass_and_one_by_one() {
    let mut rng = StdRng::seed_from_u64(17);
    for &(m, u) in &[(3, 3), (2, 1), (4, 7)] {
        let demos = random_demos(&mut rng, 2500, m, u, 1.0e4, 2.0);
        let mut flat = Accumulator::new();
        for chunk in demos.chunks(700) {
            let mut b = muster::demo::Batch::new(m, u);
            for d in chunk {
                b.push(d).unwrap();
            }
            flat.add_flat(&b).unwrap();
        }
        assert_eq!(flat.demonstrations(), 2500);
        assert_matches_two_pass(&flat, &demos, 1e-9);
        let mut one = Accumulator::new();
        demos.iter().for_each(|d| one.add(d).unwrap());
        let (a, b) = (flat.statistics().unwrap(), one.statistics().unwrap());
        for i in 0..m {
            for j in 0..u {
                assert!(close(a.y_star[i][j], b.y_star[i][j], 1e-12));
            }
        }
    }
    // Wrong shape and forgetting are refused without changing anything.
    let mut acc = Accumulator::new();
    let mut b = muster::demo::Batch::new(3, 3);
    assert!(b.push(&demo(&[&[1.0]], &[&[1]])).is_err());
    acc.add(&demo(&[&[1.0, 1.0]], &[&[1]])).unwrap();
    let before = acc.clone();
    b.push(&demo(&[&[1.0, 2.0, 3.0]], &[&[1], &[1], &[1]]))
        .unwrap();
    assert!(acc.add_flat(&b).is_err());
    assert_eq!(acc, before);
    assert!(Accumulator::with_half_life(5.0)
        .unwrap()
        .add_flat(&b)
        .is_err());
}

/// The smallest weight the parameters allow, by hand: with the paper's α=2, β=0.5, τ=2,
/// θ = 2·CV_obs + 0.5 ∈ [0.5, 2.5] holds no multiple of π, so min cos θ = cos 2.5 =
/// −0.801144 and min W = 0.5 − 0.801144/2 = 0.099428; c = 0.3 gives −0.100572 (refused).
/// With τ = −2 the extreme is max cos θ / τ = cos 0.5 / −2 = −0.438791, so c = 0.5 gives
/// 0.061209. With α = 4 (θ ∈ [0.5, 4.5] ∋ π), min cos θ = −1 and min W = 0.5 − 0.5 = 0.
#[test]
fn weight_parameters_that_can_give_negative_weights_are_refused() {
    let p = WeightParams::paper();
    assert!((p.min_weight() - (0.5 - 2.5f64.cos().abs() / 2.0)).abs() < 1e-12);
    assert!((p.min_weight() - 0.099428).abs() < 1e-6);
    p.validate().unwrap();
    let low_c = WeightParams { c: 0.3, ..p };
    assert!((low_c.min_weight() + 0.100572).abs() < 1e-6);
    let e = low_c.validate().unwrap_err().to_string();
    assert!(e.contains("negative weights"), "{e}");
    let neg_tau = WeightParams { tau: -2.0, ..p };
    assert!((neg_tau.min_weight() - 0.061209).abs() < 1e-6);
    neg_tau.validate().unwrap();
    let wide = WeightParams { alpha: 4.0, ..p };
    assert!(wide.min_weight().abs() < 1e-12);
    wide.validate().unwrap();
    // Every weight the function gives is at least min_weight.
    for i in 0..=20 {
        for j in 0..=20 {
            let (o, d) = (i as f64 / 20.0, j as f64 / 20.0);
            for q in [p, neg_tau, wide, low_c] {
                assert!(muster::infer::weight(Some(o), Some(d), &q) >= q.min_weight() - 1e-12);
            }
        }
    }
}

/// A model's CVs must be finite and non-negative where defined, and a half-life positive:
/// an infinite CV would pass through bincode and become `null` (undefined) in JSON.
#[test]
fn model_validation_covers_cvs_and_half_life() {
    let mut acc = Accumulator::new();
    acc.add(&demo(&[&[1.0, 2.0]], &[&[1]])).unwrap();
    acc.add(&demo(&[&[3.0, 2.0]], &[&[2]])).unwrap();
    let good = Model::from_statistics(&acc.statistics().unwrap(), WeightParams::default(), 1);
    good.validate().unwrap();
    let mut m = good.clone();
    m.cv_div[0] = Some(f64::INFINITY);
    assert!(m.validate().unwrap_err().to_string().contains("cv_div[0]"));
    let mut m = good.clone();
    m.cv_obs[0][1] = Some(-0.5);
    assert!(m
        .validate()
        .unwrap_err()
        .to_string()
        .contains("cv_obs[0][1]"));
    let mut m = good.clone();
    m.cv_obs[0][0] = None; // undefined (zero mean) is fine
    m.validate().unwrap();
    let mut m = good;
    m.half_life = Some(0.0);
    assert!(m.validate().unwrap_err().to_string().contains("half_life"));
}

/// Scaling by the maximum over traits, by hand: values [2, 4, –, 1] scale to
/// [0.5, 1, –, 0.25]; all zeros stay zeros (no division by 0); all undefined stay so.
#[test]
fn scale_by_max_by_hand() {
    use muster::infer::scale_by_max;
    assert_eq!(
        scale_by_max(&[Some(2.0), Some(4.0), None, Some(1.0)]),
        vec![Some(0.5), Some(1.0), None, Some(0.25)]
    );
    assert_eq!(
        scale_by_max(&[Some(0.0), Some(0.0)]),
        vec![Some(0.0), Some(0.0)]
    );
    assert_eq!(scale_by_max(&[None, None]), vec![None, None]);
}

/// A `muster.model/1` document (no formula in its parameters) reads as the paper's
/// formula without normalisation and keeps its weights; a /1 document claiming the
/// scaled formula is refused; the scaled model recomputes under another formula.
#[test]
fn model_format_1_is_read_as_the_paper_formula() {
    let mut acc = Accumulator::new();
    acc.add(&demo(&[&[1.0, 2.0]], &[&[1]])).unwrap();
    acc.add(&demo(&[&[3.0, 2.0]], &[&[2]])).unwrap();
    let st = acc.statistics().unwrap();
    let old = Model::from_statistics(&st, WeightParams::paper(), 3);
    let mut json = serde_json::to_value(&old).unwrap();
    json["format"] = "muster.model/1".into();
    let params = json["params"].as_object_mut().unwrap();
    for k in ["formula", "normalize", "no_inherent"] {
        params.remove(k);
    }
    let back = Model::from_json(&json.to_string()).unwrap();
    assert_eq!(back.params, WeightParams::paper());
    assert_eq!(back.weights, old.weights);
    json["params"]["formula"] = "scaled".into();
    let e = Model::from_json(&json.to_string()).unwrap_err().to_string();
    assert!(e.contains("muster.model/1"), "{e}");
    let scaled = Model::from_statistics(&st, WeightParams::scaled(), 3);
    assert_eq!(
        scaled.weights_with(Method::Preference, &WeightParams::paper()),
        old.weights
    );
}
