//! Known-answer tests of the classifiers in `facecorpus::learn`.

use facecorpus::learn::{
    balance, cross_validate, AdaBoost, AdaBoostParams, Classifier, ClassifierSpec, CvOptions, Mlp,
    MlpParams, Samples, Standardiser,
};

fn xor() -> Samples {
    let mut s = Samples::new(2);
    for (x, y, l) in [
        (0., 0., false),
        (0., 1., true),
        (1., 0., true),
        (1., 1., false),
    ] {
        s.push(&[x, y], l);
    }
    s
}

/// A regular grid over [0, 1]^2 labelled by `f`.
fn grid(n: usize, f: impl Fn(f64, f64) -> bool) -> Samples {
    let mut s = Samples::new(2);
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64);
            s.push(&[x, y], f(x, y));
        }
    }
    s
}

fn accuracy(c: &Classifier, s: &Samples) -> f64 {
    let ok = (0..s.rows())
        .filter(|&i| c.predict(s.row(i)) == s.y[i])
        .count();
    ok as f64 / s.rows() as f64
}

#[test]
fn mlp_learns_xor() {
    let p = MlpParams {
        hidden: vec![8],
        epochs: 1500,
        learning_rate: 0.05,
        l2: 0.0,
        batch: 4,
        ..MlpParams::default()
    };
    let c = Classifier::fit(&ClassifierSpec::Mlp(p.clone()), &xor(), 7).unwrap();
    assert_eq!(accuracy(&c, &xor()), 1.0);
    // Confident, not just on the right side of 0.5.
    for i in 0..4 {
        let pr = c.predict_proba(xor().row(i));
        assert!(if xor().y[i] { pr > 0.9 } else { pr < 0.1 }, "{pr}");
    }
    // Two hidden layers with ReLU learn it too.
    let p2 = MlpParams {
        hidden: vec![8, 8],
        activation: facecorpus::learn::Activation::Relu,
        ..p
    };
    let m = Mlp::fit(&xor(), &p2, 3).unwrap();
    for i in 0..4 {
        assert_eq!(m.predict_proba(xor().row(i)) >= 0.5, xor().y[i]);
    }
}

#[test]
fn an_mlp_ensemble_averages_its_members_and_its_first_is_the_single_network() {
    // A disc: class 1 inside radius 0.3 around (0.5, 0.5).
    let data = balance(&grid(15, |x, y| {
        (x - 0.5).powi(2) + (y - 0.5).powi(2) < 0.09
    }));
    let single = MlpParams {
        hidden: vec![8],
        epochs: 400,
        learning_rate: 0.03,
        l2: 0.0,
        ..MlpParams::default()
    };
    let five = MlpParams {
        ensemble: 5,
        ..single.clone()
    };
    let one = Classifier::fit(&ClassifierSpec::Mlp(single.clone()), &data, 11).unwrap();
    let ens = Classifier::fit(&ClassifierSpec::Mlp(five.clone()), &data, 11).unwrap();
    let Classifier::MlpEnsemble(members) = &ens else {
        panic!("ensemble = 5 gave {ens:?}");
    };
    assert_eq!(members.len(), 5);
    assert_eq!(Classifier::Mlp(members[0].clone()), one);
    assert_ne!(members[0], members[1]);
    for i in 0..data.rows() {
        let mean = members
            .iter()
            .map(|m| m.predict_proba(data.row(i)))
            .sum::<f64>()
            / 5.0;
        assert!((ens.predict_proba(data.row(i)) - mean).abs() < 1e-15);
    }
    assert!(accuracy(&ens, &data) >= 0.95, "{}", accuracy(&ens, &data));
    // The same seed gives the same ensemble; ensemble = 0 is refused.
    assert_eq!(
        Classifier::fit(&ClassifierSpec::Mlp(five), &data, 11).unwrap(),
        ens
    );
    let bad = MlpParams {
        ensemble: 0,
        ..single
    };
    let e = Classifier::fit(&ClassifierSpec::Mlp(bad), &data, 11).unwrap_err();
    assert!(e.to_string().contains("ensemble"), "{e}");
}

#[test]
fn one_stump_is_exact_on_a_threshold() {
    // Feature 0 is noise-like, feature 1 decides: class 1 iff x1 > 0.5.
    let mut s = Samples::new(2);
    for i in 0..20 {
        let x1 = i as f64 / 19.0;
        s.push(&[((i * 7) % 5) as f64, x1], x1 > 0.5);
    }
    let a = AdaBoost::fit(&s, &AdaBoostParams { rounds: 1 }).unwrap();
    assert_eq!(a.stumps.len(), 1);
    let st = &a.stumps[0];
    assert_eq!(st.feature, 1);
    assert_eq!(st.polarity, 1.0);
    // Midway between 9/19 and 10/19.
    assert!((st.threshold - 0.5).abs() < 1e-12, "{}", st.threshold);
    for i in 0..s.rows() {
        assert_eq!(a.predict_proba(s.row(i)) >= 0.5, s.y[i]);
    }
    // An exact stump stops boosting early, whatever the round limit.
    let b = AdaBoost::fit(&s, &AdaBoostParams { rounds: 50 }).unwrap();
    assert_eq!(b.stumps.len(), 1);
    // predict_proba is the logistic of twice the margin.
    let m = b.margin(s.row(19));
    assert!((b.predict_proba(s.row(19)) - 1.0 / (1.0 + (-2.0 * m).exp())).abs() < 1e-15);
}

#[test]
fn adaboost_separates_an_axis_aligned_box() {
    let inside = |x: f64, y: f64| (0.3..=0.7).contains(&x) && (0.2..=0.6).contains(&y);
    let s = grid(21, inside);
    let c = Classifier::fit(
        &ClassifierSpec::Adaboost(AdaBoostParams { rounds: 200 }),
        &s,
        0,
    )
    .unwrap();
    assert_eq!(accuracy(&c, &s), 1.0);
    // Too few rounds cannot: one stump is a half-plane.
    let one = Classifier::fit(
        &ClassifierSpec::Adaboost(AdaBoostParams { rounds: 1 }),
        &s,
        0,
    )
    .unwrap();
    assert!(accuracy(&one, &s) < 1.0);
}

#[test]
fn standardiser_statistics() {
    let mut s = Samples::new(3);
    s.push(&[1.0, 10.0, 5.0], false);
    s.push(&[3.0, 10.0, 5.0], true);
    s.push(&[5.0, 10.0, 8.0], false);
    let st = Standardiser::fit(&s).unwrap();
    assert_eq!(st.mean, vec![3.0, 10.0, 6.0]);
    assert!((st.std[0] - (8.0f64 / 3.0).sqrt()).abs() < 1e-15);
    assert_eq!(st.std[1], 1.0, "a constant feature keeps std 1");
    assert!((st.std[2] - 2.0f64.sqrt()).abs() < 1e-15);
    let z = st.apply(&s);
    assert_eq!(z.row(1), &[0.0, 0.0, -1.0 / 2.0f64.sqrt()]);
    let back: Standardiser = serde_json::from_str(&serde_json::to_string(&st).unwrap()).unwrap();
    assert_eq!(back, st);
}

#[test]
fn balance_repeats_the_rare_class() {
    let mut s = Samples::new(1);
    for i in 0..7 {
        s.push(&[i as f64], i < 2);
    }
    let b = balance(&s);
    assert_eq!(b.class_counts(), [5, 5]);
    // Rows 0 and 1 repeated: 0 three times, 1 twice.
    let zeros = (0..b.rows()).filter(|&i| b.row(i)[0] == 0.0).count();
    assert_eq!(zeros, 3);
}

#[test]
fn same_seed_same_bytes() {
    let s = grid(9, |x, y| x + y > 1.0);
    let spec = ClassifierSpec::Mlp(MlpParams::default());
    let a = serde_json::to_vec(&Classifier::fit(&spec, &s, 11).unwrap()).unwrap();
    let b = serde_json::to_vec(&Classifier::fit(&spec, &s, 11).unwrap()).unwrap();
    let c = serde_json::to_vec(&Classifier::fit(&spec, &s, 12).unwrap()).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    let back: Classifier = serde_json::from_slice(&a).unwrap();
    assert_eq!(serde_json::to_vec(&back).unwrap(), a, "floats round-trip");
}

#[test]
fn cross_validation_on_a_separable_problem() {
    // 30 groups ("faces"), 10 rows each; class 1 iff x > 0.5.
    let mut s = Samples::new(2);
    let mut groups = Vec::new();
    for g in 0..30u32 {
        for j in 0..10 {
            let x = (g as f64 * 10.0 + j as f64) / 300.0;
            // Gap around the boundary so every fold's stump generalises.
            let x = if x > 0.5 { x + 0.1 } else { x };
            s.push(&[x, (j % 3) as f64], x > 0.5);
            groups.push(g);
        }
    }
    for spec in [
        ClassifierSpec::Adaboost(AdaBoostParams::default()),
        ClassifierSpec::Mlp(MlpParams::default()),
    ] {
        let opts = CvOptions {
            folds: 10,
            seed: 5,
            ..CvOptions::default()
        };
        let r = cross_validate(&spec, &s, Some(&groups), &opts).unwrap();
        assert_eq!(r.tpr, [1.0, 1.0], "{spec:?}");
        assert_eq!(r.average, 1.0);
        assert_eq!(r.counts[0] + r.counts[1], 300);
        let r2 = cross_validate(&spec, &s, None, &opts).unwrap();
        assert_eq!(r2.tpr, [1.0, 1.0]);
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut one_class = Samples::new(1);
    one_class.push(&[0.0], true);
    one_class.push(&[1.0], true);
    let e = Classifier::fit(
        &ClassifierSpec::Adaboost(AdaBoostParams::default()),
        &one_class,
        0,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("both classes"), "{e}");
    let mut nan = xor();
    nan.x[3] = f64::NAN;
    let e = Classifier::fit(&ClassifierSpec::Mlp(MlpParams::default()), &nan, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("finite"), "{e}");
    let bad = MlpParams {
        hidden: vec![4, 4, 4],
        ..MlpParams::default()
    };
    assert!(Mlp::fit(&xor(), &bad, 0).is_err());
    // More folds than groups.
    let e = cross_validate(
        &ClassifierSpec::Adaboost(AdaBoostParams::default()),
        &xor(),
        Some(&[0, 0, 1, 1]),
        &CvOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("groups"), "{e}");
    // Unknown fields in parameters are rejected.
    assert!(serde_json::from_str::<MlpParams>(r#"{"epoch": 3}"#).is_err());
    let p: MlpParams = serde_json::from_str(r#"{"epochs": 3}"#).unwrap();
    assert_eq!(p.hidden, MlpParams::default().hidden);
}
