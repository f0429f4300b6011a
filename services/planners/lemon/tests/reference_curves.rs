//! Reeds–Shepp and Dubins lengths against the OMPL reference lengths in tests/data (1e-6 m).

use std::path::PathBuf;
use transhumus_lemon::curves::{dubins, reeds_shepp};
use transhumus_lemon::geom::pose;

#[test]
fn lengths_match_reference_csv() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/rs_dubins_reference.csv");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("the reference file {} is missing: {e}", path.display()));
    let mut n = 0;
    let (mut worst_rs, mut worst_du) = (0.0f64, 0.0f64);
    for (i, line) in text.lines().enumerate().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|s| s.trim().parse().expect("number"))
            .collect();
        assert_eq!(v.len(), 9, "line {}", i + 1);
        let a = pose(v[0], v[1], v[2]);
        let b = pose(v[3], v[4], v[5]);
        let rs = reeds_shepp(&a, &b, v[6]).length();
        let du = dubins(&a, &b, v[6]).length();
        worst_rs = worst_rs.max((rs - v[7]).abs());
        worst_du = worst_du.max((du - v[8]).abs());
        assert!(
            (rs - v[7]).abs() < 1e-6,
            "line {}: reeds-shepp {rs} vs {}",
            i + 1,
            v[7]
        );
        assert!(
            (du - v[8]).abs() < 1e-6,
            "line {}: dubins {du} vs {}",
            i + 1,
            v[8]
        );
        n += 1;
    }
    assert_eq!(n, 1000);
    println!(
        "1000 pairs: worst reeds-shepp error {worst_rs:e} m, worst dubins error {worst_du:e} m"
    );
}
