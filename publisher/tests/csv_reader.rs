//! The CSV reader reads the shared recordings and reports malformed input precisely.

use margbus_publisher::csv::{parse_str, read_recording};
use proptest::strategy::Strategy;
use std::path::PathBuf;

const HEADER: &str = "t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement";

fn data(rel: &str) -> PathBuf {
    let dir = std::env::var("MARGBUS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    dir.join(rel)
}

fn err(body: &str) -> String {
    parse_str(&format!("{HEADER}\n{body}"), "x.csv")
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn reads_a_broad_trial_with_truth_and_movement_mask() {
    let r = read_recording(&data("broad/01_undisturbed_slow_rotation_A.csv")).unwrap();
    assert_eq!(r.rows.len(), 56940);
    assert_eq!(r.rows.iter().filter(|r| r.movement).count(), 36007);
    assert_eq!(
        r.rows
            .iter()
            .filter(|r| r.q_sensor_to_enu.is_none())
            .count(),
        162
    );
    assert!((r.rows[1].t_s - 0.0035).abs() < 1e-12);
}

#[test]
fn reads_the_xio_recording_without_truth() {
    let r = read_recording(&data("xio/sensor_data.csv")).unwrap();
    assert!(r.rows.len() > 10_000);
    assert!(r
        .rows
        .iter()
        .all(|r| r.q_sensor_to_enu.is_none() && !r.movement));
}

#[test]
fn accepts_nan_sensor_values_and_reordered_or_extra_columns() {
    let text = "movement,extra,t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz\n\
                1,7,0.5,NaN,0,0,0,0,9.8,1,2,3,1,0,0,0\n";
    let rows = parse_str(text, "r.csv").unwrap();
    assert!(rows[0].gyro_rad_s.x.is_nan());
    assert!(rows[0].movement);
    assert_eq!(rows[0].t_s, 0.5);
    assert!(rows[0].q_sensor_to_enu.is_some());
}

#[test]
fn a_bad_number_names_line_and_column() {
    let e = err(
        "0,0,0,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,0\n0.01,0,abc,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,0",
    );
    assert_eq!(e, "x.csv:3: column `gy`: `abc` is not a number");
}

#[test]
fn a_short_line_is_refused_with_the_field_count() {
    let e = err("0,0,0,0,0,0,9.8,1,2,3");
    assert_eq!(e, "x.csv:2: 10 fields, the header has 15");
}

#[test]
fn an_empty_value_is_refused() {
    let e = err("0,0,,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,0");
    assert!(e.starts_with("x.csv:2: column `gy`: empty value"), "{e}");
}

#[test]
fn a_missing_column_is_named() {
    let e = parse_str("t_s,gx,gy\n0,0,0\n", "h.csv")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("h.csv:1: column `gz`: missing from the header"),
        "{e}"
    );
}

#[test]
fn time_going_backwards_is_refused() {
    let e =
        err("0.5,0,0,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,0\n0.4,0,0,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,0");
    assert_eq!(
        e,
        "x.csv:3: column `t_s`: time goes backwards: 0.4 after 0.5"
    );
}

#[test]
fn non_finite_time_and_bad_movement_are_refused() {
    assert!(err("NaN,0,0,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,0").contains("`t_s`: time must be finite"));
    assert!(err("0,0,0,0,0,0,9.8,1,2,3,NaN,NaN,NaN,NaN,2").contains("`movement`: must be 0 or 1"));
}

#[test]
fn a_non_unit_truth_quaternion_is_refused() {
    assert!(err("0,0,0,0,0,0,9.8,1,2,3,2,0,0,0,0").contains("not unit"));
}

#[test]
fn a_missing_file_and_an_empty_file_say_so() {
    let e = read_recording(std::path::Path::new("/nonexistent/r.csv")).unwrap_err();
    assert!(e.to_string().contains("cannot open"), "{e}");
    assert!(parse_str("", "e.csv")
        .unwrap_err()
        .to_string()
        .contains("empty file"));
}

/// Cases per fuzz property: 2000 by default (CI); `bench/fuzz.sh` runs 10^6.
fn fuzz_cases() -> u32 {
    std::env::var("MARGBUS_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(fuzz_cases()))]
    /// Whatever bytes arrive, the reader answers with rows or an error, never a panic.
    #[test]
    fn fuzz_arbitrary_text_never_panics(body in "[0-9a-zA-Z.,+\\-\\n ]{0,400}") {
        let _ = parse_str(&format!("{HEADER}\n{body}"), "fuzz.csv");
        let _ = parse_str(&body, "fuzz.csv");
    }

    /// Rows that look almost right (numbers, NaN, inf, missing and extra fields, stray
    /// characters) after a valid header: rows or an error naming a line, never a panic.
    #[test]
    fn fuzz_near_valid_rows_never_panic(
        rows in proptest::collection::vec(
            proptest::collection::vec(
                proptest::prop_oneof![
                    proptest::num::f64::ANY.prop_map(|v| v.to_string()),
                    proptest::strategy::Just("NaN".to_string()),
                    proptest::strategy::Just("inf".to_string()),
                    proptest::strategy::Just(String::new()),
                    "[-+0-9.eE]{1,12}",
                ],
                0..18,
            ),
            0..8,
        )
    ) {
        let body: Vec<String> = rows.iter().map(|r| r.join(",")).collect();
        match parse_str(&format!("{HEADER}\n{}", body.join("\n")), "fuzz.csv") {
            Ok(_) => {}
            Err(e) => proptest::prop_assert!(e.to_string().contains("fuzz.csv"), "{}", e),
        }
    }
}
