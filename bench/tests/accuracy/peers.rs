//! The peer adapters report body → NED like margbus's own filters: on a static tilted and
//! headed unit, each converges to the true orientation. A wrong frame conversion gives
//! errors of 90–180°, so the 2° bound tells conventions apart.

use margbus_bench::peers;
use margbus_filters::{afcf, Afcf, AttitudeFilter, Quat, Vec3};

const G: f64 = 9.81;

/// Static samples for the body → NED attitude `q`: specific force (up), field (north, 60° dip).
fn static_sample(q: &Quat) -> (Vec3, Vec3) {
    let f = q.rotate_inv(&Vec3::new(0.0, 0.0, -G));
    let dip = 60f64.to_radians();
    let h = q.rotate_inv(&Vec3::new(50.0 * dip.cos(), 0.0, 50.0 * dip.sin()));
    (f, h)
}

fn settle(f: &mut dyn AttitudeFilter, q: &Quat, seconds: f64, dt: f64) -> f64 {
    let (acc, mag) = static_sample(q);
    let w = Vec3::zeros();
    for _ in 0..(seconds / dt) as usize {
        f.update(&w, &acc, &mag, dt);
    }
    f.attitude().angle_to(q).to_degrees()
}

fn orientations() -> Vec<Quat> {
    [
        // not exactly level: a filter starting at identity NWU is then exactly 180° from
        // the truth, a saddle of gradient-descent filters such as Madgwick's
        (1.0, 2.0, 3.0),
        (20.0, -15.0, 60.0),
        (-35.0, 10.0, -120.0),
        (5.0, 40.0, 170.0),
    ]
    .iter()
    .map(|&(r, p, y): &(f64, f64, f64)| {
        Quat::from_euler(r.to_radians(), p.to_radians(), y.to_radians())
    })
    .collect()
}

#[test]
fn the_test_signal_is_what_afcf_reads_as_that_attitude() {
    for q in orientations() {
        let mut f = Afcf::new(afcf::Params::default()).unwrap();
        let e = settle(&mut f, &q, 1.0, 0.01);
        assert!(
            e < 0.5,
            "AFCF is {e}° off on the synthetic signal for {q:?}"
        );
    }
}

#[test]
fn every_peer_converges_to_the_true_body_to_ned_attitude() {
    let mut wrong = Vec::new();
    for name in peers::PEERS {
        for q in orientations() {
            let mut f = peers::build(name, 0.01).unwrap();
            let e = settle(f.as_mut(), &q, 120.0, 0.01);
            if e.is_nan() || e >= 2.0 {
                wrong.push(format!("{name} is {e:.2}° off at {:?}", q.to_euler()));
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn unknown_peer_name_is_none() {
    assert!(peers::build("kalman-of-the-week", 0.01).is_none());
}

#[test]
fn the_accuracy_harness_reproduces_vqf_on_broad_trial_01() {
    // vqf-rs through the adapter and margbus's BROAD metrics give the figure the `vqf`
    // package 2.1.2 gets on this file (../shared/data/README.md: 1.99°)
    let out = std::env::temp_dir().join(format!("margbus-acc-{}", std::process::id()));
    let data = margbus_bench::data_dir().join("broad");
    let md = margbus_bench::accuracy::run(
        &data,
        &["01_".to_string()],
        &["afcf".to_string(), "vqf".to_string()],
        &out,
        &Default::default(),
    )
    .unwrap();
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("accuracy.json")).unwrap()).unwrap();
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{md}");
    let vqf = rows.iter().find(|r| r["filter"] == "vqf").unwrap();
    let total = vqf["total_rmse_deg"].as_f64().unwrap();
    assert!((total - 1.99).abs() < 0.02, "vqf total RMSE {total}");
    assert!(md.contains("*Madgwick, published*"), "{md}");
    let _ = std::fs::remove_dir_all(out);
}
