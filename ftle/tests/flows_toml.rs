//! `sph_core::flows::AnalyticFlow` as the scene file spells it: tagged by
//! `type` (kebab-case), unknown keys rejected.

use sph_core::flows::AnalyticFlow;

#[test]
fn flows_deserialise_from_tagged_toml_tables() {
    let g: AnalyticFlow =
        toml::from_str("type = \"double-gyre\"\na = 0.1\nepsilon = 0.25\nomega = 0.6283185307")
            .unwrap();
    assert_eq!(
        g,
        AnalyticFlow::DoubleGyre {
            a: 0.1,
            epsilon: 0.25,
            omega: 0.6283185307
        }
    );
    assert_eq!(g.dim(), Some(2));
    let l: AnalyticFlow = toml::from_str(
        "type = \"linear\"\na = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0]]",
    )
    .unwrap();
    assert_eq!(l.dim(), None);
    assert_eq!(l.velocity([2.0, 3.0, 0.0], 0.0), [2.0, -3.0, 0.0]);
    let abc: AnalyticFlow = toml::from_str("type = \"abc\"\na = 1.0\nb = 0.7\nc = 0.4").unwrap();
    assert_eq!(abc.dim(), Some(3));
}

#[test]
fn unknown_keys_and_types_are_errors() {
    let e = toml::from_str::<AnalyticFlow>(
        "type = \"double-gyre\"\na = 0.1\nepsilon = 0.0\nomega = 0.0\nspeed = 3.0",
    );
    assert!(e.is_err(), "unknown key accepted");
    let e = toml::from_str::<AnalyticFlow>("type = \"vortex\"\na = 0.1");
    assert!(e.is_err());
    let e = toml::from_str::<AnalyticFlow>("type = \"abc\"\na = 1.0\nb = 0.7");
    assert!(
        e.unwrap_err().to_string().contains("c"),
        "missing key named"
    );
}
