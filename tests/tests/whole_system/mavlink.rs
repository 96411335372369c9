//! `margbus-mavlink` against pymavlink, a receiver margbus did not write: the messages decode,
//! come at the configured rates, carry the logged attitude, and the attitude stops when the
//! estimator's input goes stale.

use margbus_tests::*;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

type Msg = serde_json::Map<String, serde_json::Value>;

fn f(m: &Msg, k: &str) -> f64 {
    m[k].as_f64().unwrap_or_else(|| panic!("{k} in {m:?}"))
}

#[test]
fn pymavlink_decodes_the_attitude_at_its_rates_and_it_stops_when_the_input_is_stale() {
    let (dom, out, o, _clean) = case("mavlink");
    let port = free_udp_port();
    let rx_file = out.join("rx.jsonl");
    let mut rx = Command::new(clients_python());
    rx.arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("clients/mavlink_rx.py"))
        .args(["--listen", &format!("udpin:127.0.0.1:{port}")])
        .args(["--seconds", "60"])
        .arg("--out")
        .arg(&rx_file);
    let rx = start_cmd("mavlink_rx.py", rx);
    let target = format!("udpout:127.0.0.1:{port}");
    let rates = "--attitude-quaternion-hz 50 --attitude-hz 20 --highres-imu-hz 100";
    let [est, log, mav, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-estimator --report-every-s 0 --out {o}"),
            &format!("margbus-logger --csv --attitude {DEFAULT_FILTER} --out {o}"),
            &format!("margbus-mavlink --target {target} {rates} --out {o}"),
            "margbus-ingest --wait-subscribers 3 sim",
        ],
    );
    std::thread::sleep(Duration::from_millis(3000));
    ingest.stop();
    let stopped = margbus_runtime::now_ns();
    // the receiver listens on for two heartbeat periods after the input stopped, however
    // long the processes took to start (seconds under qemu-user)
    std::thread::sleep(Duration::from_millis(2300));
    stop_all([rx, mav, log, est]);
    assert_domain_clean(&dom);

    let msgs: Vec<Msg> = read_json_lines(&rx_file);
    let of = |t: &str| -> Vec<&Msg> { msgs.iter().filter(|m| m["mavpackettype"] == t).collect() };
    let t_ns = |m: &Msg| m["_t_ns"].as_u64().unwrap();
    for m in &msgs {
        assert_eq!(m["_mavlink2"], true, "MAVLink 2 framing: {m:?}");
        assert_eq!(m["_sysid"], 1);
        assert_eq!(m["_compid"], 191);
    }
    // rates over the second before the ingest stopped
    let window = (stopped - 1_500_000_000, stopped - 500_000_000);
    for (t, hz) in [
        ("ATTITUDE_QUATERNION", 50.0),
        ("ATTITUDE", 20.0),
        ("HIGHRES_IMU", 100.0),
    ] {
        let n = of(t)
            .iter()
            .filter(|m| (window.0..window.1).contains(&t_ns(m)))
            .count() as f64;
        assert!(
            (n - hz).abs() <= 0.1 * hz,
            "{t}: {n} in 1 s, configured {hz} Hz"
        );
    }
    let beats = of("HEARTBEAT");
    assert!(
        beats.len() >= 4,
        "{} heartbeats in 5 s or more",
        beats.len()
    );
    // the median gap: the receiver stamps a message when it reads it, so a reader stalled
    // under load stamps one beat late, and first-to-last over the span read 1.14 Hz once
    // (the tests 4 at a time beside a cargo install)
    let mut gaps: Vec<f64> = beats
        .windows(2)
        .map(|w| (t_ns(w[1]) - t_ns(w[0])) as f64 / 1e9)
        .collect();
    gaps.sort_by(f64::total_cmp);
    let gap = gaps[gaps.len() / 2];
    assert!(
        (gap - 1.0).abs() <= 0.1,
        "heartbeat every {gap} s: {gaps:?}"
    );
    assert_eq!(beats[0]["type"], 18, "MAV_TYPE_ONBOARD_CONTROLLER");
    assert_eq!(beats[0]["autopilot"], 8, "MAV_AUTOPILOT_INVALID");

    // every quaternion is one the estimator logged (float32: within 1e-6)
    let (_, rows) = read_csv(&out.join(format!("attitude_{DEFAULT_FILTER}.csv")));

    // the settled flags at 1 Hz, as ESTIMATOR_STATUS and NAMED_VALUE_INT SETTLED, each a
    // value the estimator logged (its flags column), the two agreeing on the tilt
    let logged: BTreeSet<i64> = rows
        .iter()
        .map(|r| ((r[7] as u32 >> 20) & 3) as i64)
        .collect();
    let status = of("ESTIMATOR_STATUS");
    let settled = of("NAMED_VALUE_INT");
    assert!(
        status.len() >= 2 && settled.len() >= 2,
        "{} ESTIMATOR_STATUS, {} NAMED_VALUE_INT",
        status.len(),
        settled.len()
    );
    for m in &settled {
        assert_eq!(m["name"], "SETTLED", "{m:?}");
        let v = m["value"].as_i64().unwrap();
        assert!(
            logged.contains(&v),
            "SETTLED {v}: the estimator logged {logged:?}"
        );
    }
    let tilt: BTreeSet<i64> = status
        .iter()
        .map(|m| m["flags"].as_i64().unwrap() & 1)
        .collect();
    assert!(
        tilt.iter().all(|t| logged.iter().any(|l| l & 1 == *t)),
        "{tilt:?} {logged:?}"
    );
    let quats = of("ATTITUDE_QUATERNION");
    assert!(quats.len() > 100, "{} ATTITUDE_QUATERNION", quats.len());
    for m in &quats {
        let q = [f(m, "q1"), f(m, "q2"), f(m, "q3"), f(m, "q4")];
        let best = rows
            .iter()
            .map(|r| (0..4).map(|i| (r[3 + i] - q[i]).abs()).fold(0.0, f64::max))
            .fold(f64::INFINITY, f64::min);
        assert!(
            best <= 1e-6,
            "ATTITUDE_QUATERNION {q:?}: nearest logged {best}"
        );
    }
    // ATTITUDE is the same attitude as ZYX Euler angles
    for m in of("ATTITUDE") {
        let (r, p, y) = (f(m, "roll"), f(m, "pitch"), f(m, "yaw"));
        let q = margbus_filters::Quat::from_euler(r, p, y).to_array();
        let best = rows
            .iter()
            .map(|row| {
                let d: f64 = (0..4).map(|i| row[3 + i] * q[i]).sum();
                1.0 - d.abs()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            best < 1e-9,
            "ATTITUDE {r} {p} {y} matches no logged attitude ({best})"
        );
    }
    // HIGHRES_IMU carries the ingest's samples
    let (_, marg) = read_csv(&out.join("marg.csv"));
    let imu = of("HIGHRES_IMU");
    assert!(imu.len() > 200, "{} HIGHRES_IMU", imu.len());
    for m in &imu {
        let g = [f(m, "xgyro"), f(m, "ygyro"), f(m, "zgyro")];
        let a = [f(m, "xacc"), f(m, "yacc"), f(m, "zacc")];
        let hit = marg.iter().any(|r| {
            (0..3).all(|i| (r[1 + i] - g[i]).abs() <= 1e-6 * r[1 + i].abs().max(1.0))
                && (0..3).all(|i| (r[4 + i] - a[i]).abs() <= 1e-5 * r[4 + i].abs().max(1.0))
        });
        assert!(hit, "HIGHRES_IMU {g:?} {a:?} is no logged sample");
        assert_eq!(m["fields_updated"].as_u64().unwrap() & 0x3f, 0x3f, "{m:?}");
    }
    // stale input: no attitude once the estimator's 20 ms input deadline and the 20 ms
    // staleness limit have passed; the heartbeat goes on and says so
    let late = quats
        .iter()
        .chain(of("ATTITUDE").iter())
        .filter(|m| t_ns(m) > stopped + 200_000_000)
        .count();
    assert_eq!(late, 0, "attitudes after the input went stale");
    let after: Vec<&&Msg> = beats
        .iter()
        .filter(|m| t_ns(m) > stopped + 200_000_000)
        .collect();
    assert!(!after.is_empty(), "no heartbeat after the input went stale");
    assert!(
        after.iter().all(|m| m["system_status"] == 5),
        "MAV_STATE_CRITICAL"
    );
    let s: margbus_runtime::summary::Mavlink = summary(&out, "");
    assert!(s.attitude_withheld_stale > 0, "{s:?}");
}
