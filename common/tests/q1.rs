//! Q1 against Qhull: the fixture's wrench sets and their Q1 as `scipy.spatial.ConvexHull`
//! measures it (`tests/fixtures/q1_scipy.py` writes them).

use nalgebra::Vector6;
use serde::Deserialize;
use unidex_common::metrics::epsilon_quality;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    wrenches: Vec<[f64; 6]>,
    q1: f64,
}

#[test]
fn q1_matches_scipy_on_grasp_wrench_sets() {
    let fixture: Fixture =
        serde_json::from_str(include_str!("fixtures/q1_scipy.json")).expect("the fixture parses");
    assert!(fixture.cases.len() >= 10);
    let mut positive = 0;
    for case in &fixture.cases {
        let wrenches: Vec<Vector6<f64>> = case.wrenches.iter().map(|w| Vector6::from(*w)).collect();
        let ours = epsilon_quality(&wrenches).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        println!("{}: ours {ours:.12}, scipy {:.12}", case.name, case.q1);
        assert!(
            (ours - case.q1).abs() <= 1e-9 * case.q1.max(1.0),
            "{}: ours {ours}, scipy {}",
            case.name,
            case.q1
        );
        positive += usize::from(case.q1 > 0.0);
    }
    assert!(positive >= 8, "the fixture exercises force closure: {positive} cases with Q1 > 0");
}
