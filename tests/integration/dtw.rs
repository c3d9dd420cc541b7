//! DTW against dtaidistance 2.5.1 (`tests/data/dtw.json`) and against a naive O(nm)
//! reference written straight from the definition.

use dqaas::dtw::{accumulated_cost, align, distance, Series, Window};
use proptest::prelude::*;
use serde::Deserialize;

#[derive(Deserialize)]
struct Vectors {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    window: Option<usize>,
    distance: f64,
    alignment: Vec<usize>,
}

fn flat(rows: &[Vec<f64>]) -> (Vec<f64>, usize) {
    (rows.concat(), rows[0].len())
}

#[test]
fn agrees_with_dtaidistance() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/dtw.json"))
        .unwrap();
    let vectors: Vectors = serde_json::from_str(&text).unwrap();
    assert!(vectors.cases.len() >= 40);
    for (k, case) in vectors.cases.iter().enumerate() {
        let (a, d) = flat(&case.a);
        let (b, _) = flat(&case.b);
        let (a, b) = (Series::new(&a, d), Series::new(&b, d));
        let w = Window::from_option(case.window);
        let al = align(a, b, w);
        let rel = (al.distance - case.distance).abs() / case.distance.abs().max(1e-300);
        assert!(
            rel <= 1e-9,
            "case {k}: distance {} vs {}",
            al.distance,
            case.distance
        );
        assert_eq!(al.indices, case.alignment, "case {k}: alignment");
        assert_eq!(
            distance(a, b, w),
            al.distance,
            "case {k}: distance() == align().distance"
        );
    }
}

/// The textbook recurrence on a full (n+1) x (m+1) matrix.
fn naive(
    a: &[f64],
    b: &[f64],
    d: usize,
    window: Option<usize>,
) -> (f64, Vec<usize>, Vec<Vec<f64>>) {
    let (n, m) = (a.len() / d, b.len() / d);
    let w = window.unwrap_or(n.max(m));
    let mut acc = vec![vec![f64::INFINITY; m + 1]; n + 1];
    acc[0][0] = 0.0;
    for i in 0..n {
        let lo = (i + 1).saturating_sub(n.saturating_sub(m) + w);
        let hi = m.min(i + m.saturating_sub(n) + w);
        for j in lo..hi {
            let mut c = 0.0;
            for k in 0..d {
                let t = a[i * d + k] - b[j * d + k];
                c += t * t;
            }
            acc[i + 1][j + 1] = c + acc[i][j].min(acc[i][j + 1]).min(acc[i + 1][j]);
        }
    }
    let argmins = (1..=n)
        .map(|i| {
            let row = &acc[i][1..];
            (0..m).fold(0, |best, j| if row[j] < row[best] { j } else { best })
        })
        .collect();
    let matrix = acc[1..].iter().map(|r| r[1..].to_vec()).collect();
    (acc[n][m].sqrt(), argmins, matrix)
}

fn series(max_len: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, usize)> {
    (1usize..7, 1usize..max_len, 1usize..max_len).prop_flat_map(|(d, n, m)| {
        (
            prop::collection::vec(-3.0f64..3.0, n * d),
            prop::collection::vec(-3.0f64..3.0, m * d),
            Just(d),
        )
    })
}

proptest! {
    #[test]
    fn matches_naive_reference((a, b, d) in series(60), window in prop::option::of(0usize..40)) {
        let w = Window::from_option(window);
        let (dist, argmins, matrix) = naive(&a, &b, d, window);
        let al = align(Series::new(&a, d), Series::new(&b, d), w);
        prop_assert_eq!(al.distance, dist);
        prop_assert_eq!(al.indices, argmins);
        let acc = accumulated_cost(Series::new(&a, d), Series::new(&b, d), w);
        for (i, row) in matrix.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                prop_assert_eq!(acc[(i, j)], v);
            }
        }
    }

    #[test]
    fn distance_to_itself_is_zero_and_aligns_on_the_diagonal((a, _b, d) in series(80)) {
        let s = Series::new(&a, d);
        let al = align(s, s, Window::Full);
        prop_assert_eq!(al.distance, 0.0);
        // Every row reaches cost 0 on the diagonal, so the first minimum is at or before it.
        for (t, &j) in al.indices.iter().enumerate() {
            prop_assert!(j <= t);
        }
    }

    #[test]
    fn distance_is_symmetric((a, b, d) in series(60)) {
        let (x, y) = (Series::new(&a, d), Series::new(&b, d));
        prop_assert_eq!(distance(x, y, Window::Full), distance(y, x, Window::Full));
    }
}
