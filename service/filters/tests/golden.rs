//! Conformance with the independent reference implementation (SPEC §11.2, §11.3):
//! `golden_100hz.csv`, `golden_edge.csv` and `test_vectors.json` in `../shared/data/golden`.

mod common;

use common::{max_diff, Table};
use margbus_filters::afcf::{self, AccOn, Params};
use margbus_filters::ekf;
use margbus_filters::markley::{markley, markley_unguarded, Branch};
use margbus_filters::math::DEG;
use margbus_filters::{Afcf, AttitudeFilter, Ekf, Flags, Quat, Vec3};

const GYRO: [&str; 3] = ["gx", "gy", "gz"];
const FORCE: [&str; 3] = ["fx", "fy", "fz"];
const MAG: [&str; 3] = ["hx", "hy", "hz"];

/// The golden files' AFCF settings (test_vectors.json `golden_csv.afcf`).
fn golden_afcf() -> Params {
    Params {
        mu_a0: 0.01,
        mu_m0: 0.01,
        scale_with_dt: false,
        ..Params::spec()
    }
}

fn golden_ekf() -> ekf::Params {
    ekf::Params {
        // sigma_w = 0.1 deg/s per sample at 100 Hz
        gyro_noise_density: 0.0017453292519943296 * 0.1,
        gyro_bias_walk: 1e-4,
        gyro_bias_sigma0: 0.5 * DEG,
        sigma_acc: 0.05,
        sigma_mag: 0.05,
        mag_dip_rad: Some(55.0 * DEG),
        init: ekf::Init::TwoVector,
        gated: false,
        ..ekf::Params::default()
    }
}

fn run_100hz(filter: &mut dyn AttitudeFilter, column: &str, tol: f64) {
    let t = Table::read("golden/golden_100hz.csv");
    assert_eq!(t.rows.len(), 301);
    let mut worst: f64 = 0.0;
    for r in 0..t.rows.len() {
        let est = filter.update(&t.vec3(r, GYRO), &t.vec3(r, FORCE), &t.vec3(r, MAG), 0.01);
        let d = max_diff(&est.q, &t.quat(r, &format!("{column}_q")));
        assert!(
            d <= tol,
            "{column} row {r}: |dq| = {d:e} > {tol:e}: got {:?}",
            est.q
        );
        worst = worst.max(d);
    }
    eprintln!("{column}: worst component difference {worst:e}");
}

#[test]
fn afcf_reproduces_golden_100hz() {
    run_100hz(&mut Afcf::new(golden_afcf()).unwrap(), "afcf", 1e-9);
}

#[test]
fn fcf_reproduces_golden_100hz() {
    run_100hz(&mut Afcf::new(golden_afcf().fcf()).unwrap(), "fcf", 1e-9);
}

#[test]
fn afcf_pred_reproduces_golden_100hz() {
    let p = Params {
        acc_on: AccOn::Pred,
        ..golden_afcf()
    };
    run_100hz(&mut Afcf::new(p).unwrap(), "afcf_pred", 1e-9);
}

#[test]
fn afcf_hw_reproduces_golden_100hz() {
    let p = Params {
        mu_m0: 0.3,
        ..golden_afcf()
    };
    run_100hz(&mut Afcf::new(p).unwrap(), "afcf_hw", 1e-9);
}

#[test]
fn ekf_reproduces_golden_100hz() {
    run_100hz(&mut Ekf::new(golden_ekf()).unwrap(), "ekf", 1e-7);
}

#[test]
fn scaled_gain_at_dt_ref_stays_within_golden_tolerance() {
    let p = Params {
        scale_with_dt: true,
        ..golden_afcf()
    };
    run_100hz(&mut Afcf::new(p).unwrap(), "afcf", 1e-9);
}

/// Per-path counts of the edge file, from the filter's own flags.
#[derive(Default, Debug, PartialEq)]
struct Coverage {
    rejected_dt: usize,
    reinit: usize,
    gyro_invalid: usize,
    acc_invalid: usize,
    acc_init: usize,
    seed_guard: usize,
    acc_partial: usize,
    acc_zero: usize,
    mag_invalid: usize,
    mag_init: usize,
    mag_partial: usize,
    mag_zero: usize,
    mag_parallel: usize,
    markley_run: usize,
    rotated: usize,
    alpha_neg: usize,
    flipped: usize,
}

fn run_edge(params: Params, column: &str, check_bools: bool) -> Coverage {
    let t = Table::read("golden/golden_edge.csv");
    assert_eq!(t.rows.len(), 1745);
    let mut f = Afcf::new(params).unwrap();
    let mut c = Coverage::default();
    for r in 0..t.rows.len() {
        let est = f.update(
            &t.vec3(r, GYRO),
            &t.vec3(r, FORCE),
            &t.vec3(r, MAG),
            t.get(r, "dt"),
        );
        let d = max_diff(&est.q, &t.quat(r, &format!("{column}_q")));
        assert!(d <= 1e-9, "{column} edge row {r}: |dq| = {d:e}");
        if check_bools {
            let av = t.get(r, "afcf_attitude_valid") == 1.0;
            let hv = t.get(r, "afcf_heading_valid") == 1.0;
            assert_eq!(est.flags.contains(Flags::ATTITUDE_VALID), av, "row {r}");
            assert_eq!(est.flags.contains(Flags::HEADING_VALID), hv, "row {r}");
        }
        let fl = est.flags;
        let n = |x: Flags| fl.contains(x) as usize;
        c.rejected_dt += n(Flags::REJECTED_DT);
        c.reinit += n(Flags::REINIT);
        c.gyro_invalid += n(Flags::GYRO_INVALID);
        c.acc_invalid += n(Flags::ACC_INVALID);
        c.acc_init += n(Flags::ACC_INIT);
        c.seed_guard += n(Flags::SEED_GUARD);
        c.acc_partial += n(Flags::ACC_DOWNWEIGHTED);
        c.acc_zero += n(Flags::ACC_REJECTED);
        c.mag_invalid += n(Flags::MAG_INVALID);
        c.mag_init += n(Flags::MAG_INIT);
        c.mag_partial += n(Flags::MAG_DOWNWEIGHTED);
        c.mag_zero += n(Flags::MAG_REJECTED);
        c.mag_parallel += n(Flags::MAG_PARALLEL);
        let ran = est.mu_m > 0.0;
        c.markley_run += ran as usize;
        if ran {
            c.rotated += n(Flags::MARKLEY_ROTATED);
            c.alpha_neg += n(Flags::MARKLEY_ALPHA_NEGATIVE);
            c.flipped += n(Flags::SIGN_FLIPPED);
        }
    }
    c
}

#[test]
fn afcf_reproduces_golden_edge_file_and_hits_every_path() {
    let c = run_edge(golden_afcf(), "afcf", true);
    let expected = Coverage {
        rejected_dt: 4,
        reinit: 2,
        gyro_invalid: 2,
        acc_invalid: 4,
        acc_init: 3,
        seed_guard: 1,
        acc_partial: 25,
        acc_zero: 163,
        mag_invalid: 3,
        mag_init: 3,
        mag_partial: 18,
        mag_zero: 148,
        mag_parallel: 1,
        markley_run: 1588,
        rotated: 769,
        alpha_neg: 150,
        flipped: 819,
    };
    assert_eq!(c, expected);
}

#[test]
fn fcf_reproduces_golden_edge_file_and_hits_every_path() {
    let c = run_edge(golden_afcf().fcf(), "fcf", false);
    assert_eq!(c.rejected_dt, 4);
    assert_eq!(
        c.reinit, 0,
        "FCF integrates long gaps, it does not re-initialise"
    );
    assert_eq!(c.gyro_invalid, 2);
    assert_eq!(c.acc_invalid, 4);
    assert_eq!(c.mag_invalid, 3);
    assert_eq!(c.mag_parallel, 0);
    assert_eq!(c.markley_run, 1738);
    assert_eq!(c.rotated, 1137);
    assert_eq!(c.alpha_neg, 398);
    assert_eq!(c.flipped, 612);
}

// ---- test_vectors.json ------------------------------------------------------------------

fn vectors() -> serde_json::Value {
    let p = common::data_dir().join("golden/test_vectors.json");
    // The file writes Python's non-standard `Infinity`/`NaN`; JSON has no such literals.
    let text = std::fs::read_to_string(p)
        .unwrap()
        .replace("-Infinity", "\"-inf\"")
        .replace("Infinity", "\"inf\"")
        .replace("NaN", "\"nan\"");
    serde_json::from_str(&text).unwrap()
}

/// A number, or one of the non-finite spellings mapped to strings by [`vectors`].
fn num(v: &serde_json::Value) -> f64 {
    v.as_f64()
        .or_else(|| v.as_str().and_then(|s| s.parse().ok()))
        .unwrap_or_else(|| panic!("not a number: {v}"))
}

fn v3(v: &serde_json::Value) -> Vec3 {
    Vec3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

fn q4(v: &serde_json::Value) -> Quat {
    Quat::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
        v[3].as_f64().unwrap(),
    )
}

#[test]
fn euler_vectors_give_q_and_c_gb() {
    let v = vectors();
    let cases = v["euler"].as_array().unwrap();
    assert!(!cases.is_empty());
    for case in cases {
        let rpy = v3(&case["rpy_deg"]) * DEG;
        let q = Quat::from_euler(rpy.x, rpy.y, rpy.z);
        assert!(max_diff(&q, &q4(&case["q"])) < 1e-12, "{case}");
        let c = q.c_gb();
        for i in 0..3 {
            for j in 0..3 {
                let want = case["C_gb"][i][j].as_f64().unwrap();
                assert!((c[(i, j)] - want).abs() < 1e-12, "{case} C_gb[{i}][{j}]");
            }
        }
    }
}

#[test]
fn ramp_vectors() {
    let v = vectors();
    for case in v["ramp"].as_array().unwrap() {
        let e = num(&case["e"]);
        let want = case["f"].as_f64().unwrap();
        let got = afcf::ramp(e, 0.1, 0.2, 1.0 / (0.2 - 0.1));
        assert!((got - want).abs() < 1e-12, "f({e}) = {got}, want {want}");
    }
}

#[test]
fn markley_vectors_sign_and_branch_included() {
    let v = vectors();
    let cases = v["markley"].as_array().unwrap();
    let (mut neg, mut rot) = (0, 0);
    for case in cases {
        let (b1, b2, r1, r2) = (
            v3(&case["b1"]),
            v3(&case["b2"]),
            v3(&case["r1"]),
            v3(&case["r2"]),
        );
        let (s1, s2) = (
            case["w"][0].as_f64().unwrap(),
            case["w"][1].as_f64().unwrap(),
        );
        let branch = |s: &serde_json::Value| match s.as_str().unwrap() {
            "alpha>=0" => Branch::AlphaNonNegative,
            "alpha<0" => Branch::AlphaNegative,
            other => panic!("branch {other}"),
        };
        let sol = markley([&b1, &b2], [&r1, &r2], [s1, s2]).expect("guarded Markley");
        assert!(max_diff(&sol.q, &q4(&case["q_guarded"])) < 1e-12, "{case}");
        assert_eq!(sol.branch, branch(&case["branch_guarded"]), "{case}");
        assert_eq!(sol.rotated, case["rotated"].as_bool().unwrap(), "{case}");
        neg += (sol.branch == Branch::AlphaNegative) as usize;
        rot += sol.rotated as usize;
        match case.get("q_raw") {
            Some(serde_json::Value::Null) => {
                let raw = markley_unguarded([&b1, &b2], [&r1, &r2], [s1, s2]);
                assert!(
                    raw.is_none_or(|s| !s.q.is_finite()),
                    "raw formula must be singular here"
                );
            }
            Some(qr) => {
                let raw = markley_unguarded([&b1, &b2], [&r1, &r2], [s1, s2]).expect("raw");
                assert!(max_diff(&raw.q, &q4(qr)) < 1e-9, "{case}");
                assert_eq!(raw.branch, branch(&case["branch_raw"]));
            }
            None => {}
        }
        if let Some(truth) = case.get("truth_q").filter(|t| !t.is_null()) {
            assert!(sol.q.angle_to(&q4(truth)) < 1e-7, "{case}");
        }
    }
    assert!(
        neg > 0 && rot > 0,
        "both branches and the guard are exercised"
    );
}

#[test]
fn projector_vector() {
    let v = vectors();
    let p = &v["projector"];
    let got = afcf::project(&v3(&p["a"]), &q4(&p["q"]));
    assert!(max_diff(&got, &q4(&p["P_a_q"])) < 1e-12, "{got:?}");
}
