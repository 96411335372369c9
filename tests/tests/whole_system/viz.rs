//! `margbus-viz` against a WebSocket client margbus did not write (Python `websockets`,
//! subprotocol `foxglove.sdk.v1`): it subscribes, and the attitude it decodes is the logged
//! one, at the configured rate; the shipped layout names only topics that exist.

use margbus_tests::*;
use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

type Msg = serde_json::Value;

#[test]
fn a_foxglove_websocket_client_receives_the_logged_attitude_at_the_configured_rate() {
    let (dom, out, o, _clean) = case("viz");
    let port = free_tcp_port().to_string();
    let [est, log, ctl, viz] = start_lines(
        &dom,
        [
            "margbus-estimator --report-every-s 0",
            &format!("margbus-logger --csv --attitude {DEFAULT_FILTER} --out {o}"),
            &format!("margbus-controller --engage valid --out {o}"),
            &format!("margbus-viz --port {port} --rate-hz 50 --out {o}"),
        ],
    );
    let rx_file = out.join("foxglove_rx.jsonl");
    let mut rx = Command::new(clients_python());
    rx.arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("clients/foxglove_rx.py"))
        .args(["--url", &format!("ws://127.0.0.1:{port}")])
        .arg("--out")
        .arg(&rx_file);
    let rx = start_cmd("foxglove_rx.py", rx);
    let ingest = start_line(&dom, "margbus-ingest --wait-subscribers 2 sim");
    std::thread::sleep(Duration::from_millis(3000));
    ingest.stop();
    std::thread::sleep(Duration::from_millis(200));
    stop_all([rx, viz, ctl, log, est]);
    assert_domain_clean(&dom);

    let lines: Vec<Msg> = read_json_lines(&rx_file);
    assert_eq!(lines[0]["_subprotocol"], "foxglove.sdk.v1");
    let advertised: HashMap<String, Msg> = lines
        .iter()
        .filter_map(|l| l.get("_advertised"))
        .map(|c| (c["topic"].as_str().unwrap().to_string(), c.clone()))
        .collect();
    let att_topic = format!("margbus/attitude/{DEFAULT_FILTER}");
    let tf_topic = format!("margbus/tf/{DEFAULT_FILTER}");
    for (t, schema) in [
        (att_topic.as_str(), "margbus.Attitude"),
        (tf_topic.as_str(), "foxglove.FrameTransform"),
        ("margbus/actuator", "margbus.ActuatorCommand"),
    ] {
        let c = advertised
            .get(t)
            .unwrap_or_else(|| panic!("{t} not advertised: {advertised:?}"));
        assert_eq!(c["schemaName"], schema);
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaEncoding"], "jsonschema");
    }
    let of = |t: &str| -> Vec<&Msg> { lines.iter().filter(|l| l["topic"] == t).collect() };

    // every attitude is one the logger logged (same seq, same quaternion)
    let (_, rows) = read_csv(&out.join(format!("attitude_{DEFAULT_FILTER}.csv")));
    let logged: HashMap<u64, [f64; 4]> = rows
        .iter()
        .map(|r| (r[0] as u64, [r[3], r[4], r[5], r[6]]))
        .collect();
    let atts = of(&att_topic);
    assert!(atts.len() > 100, "{} attitude messages in 3 s", atts.len());
    for m in &atts {
        let d = &m["data"];
        let q: Vec<f64> = (0..4)
            .map(|i| d["q_body_to_ned"][i].as_f64().unwrap())
            .collect();
        let want = logged
            .get(&d["seq"].as_u64().unwrap())
            .unwrap_or_else(|| panic!("seq {} never logged", d["seq"]));
        for i in 0..4 {
            // JSON decimals both ways: within a few ulp
            assert!((q[i] - want[i]).abs() < 1e-12, "{q:?} vs {want:?}");
        }
        let [r, p, y] = margbus_filters::Quat::from_array(*want).to_euler();
        assert!((d["roll_deg"].as_f64().unwrap() - r.to_degrees()).abs() < 1e-9);
        assert!((d["pitch_deg"].as_f64().unwrap() - p.to_degrees()).abs() < 1e-9);
        assert!((d["yaw_deg"].as_f64().unwrap() - y.to_degrees()).abs() < 1e-9);
        // the settled flags spelled out, as the flags say
        let flags = d["flags"].as_u64().unwrap() as u32;
        use margbus_msg::attitude_flags as af;
        assert_eq!(d["tilt_settled"], flags & af::TILT_SETTLED != 0, "{d}");
        assert_eq!(
            d["heading_settled"],
            flags & af::HEADING_SETTLED != 0,
            "{d}"
        );
        assert_eq!(d["estimator"], DEFAULT_FILTER);
    }
    // the configured 50 Hz (±10 %) over the middle second, and never above 100 Hz
    let t = |m: &Msg| m["_t_ns"].as_u64().unwrap();
    let (t0, t1) = (t(atts[0]), t(atts[atts.len() - 1]));
    let mid = (t0 + t1) / 2;
    let n = atts
        .iter()
        .filter(|m| (mid - 500_000_000..mid + 500_000_000).contains(&t(m)))
        .count() as f64;
    assert!(
        (n - 50.0).abs() <= 5.0,
        "{n} attitude messages in 1 s at 50 Hz"
    );
    let seqs: BTreeSet<u64> = atts
        .iter()
        .map(|m| m["data"]["seq"].as_u64().unwrap())
        .collect();
    assert_eq!(seqs.len(), atts.len(), "an attitude sent twice");

    // the 3D panel's transform is the same attitude, x-y-z-w
    let tfs = of(&tf_topic);
    assert!(
        tfs.len().abs_diff(atts.len()) <= 1,
        "{} transforms",
        tfs.len()
    );
    let sent: Vec<Vec<f64>> = atts
        .iter()
        .map(|a| {
            (0..4)
                .map(|i| a["data"]["q_body_to_ned"][i].as_f64().unwrap())
                .collect()
        })
        .collect();
    for m in &tfs {
        let d = &m["data"];
        assert_eq!(d["parent_frame_id"], "ned");
        assert_eq!(d["child_frame_id"], format!("body_frd/{DEFAULT_FILTER}"));
        let r = &d["rotation"];
        let q: Vec<f64> = ["w", "x", "y", "z"]
            .iter()
            .map(|k| r[*k].as_f64().unwrap())
            .collect();
        assert!(sent.contains(&q), "transform {q:?} is no attitude sent");
    }
    // the controller's state
    let act = of("margbus/actuator");
    assert!(
        act.iter().any(|m| m["data"]["state_name"] == "active"),
        "{} actuator messages, none active",
        act.len()
    );

    // the shipped layout names topics the server advertises (the logger's MCAP has the
    // same attitude and transform topics: tests/pipeline.rs)
    let layout = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/foxglove/margbus.json"),
    )
    .unwrap();
    let layout: Msg = serde_json::from_str(&layout).unwrap();
    let mut named = BTreeSet::new();
    fn walk(v: &Msg, named: &mut BTreeSet<String>) {
        match v {
            Msg::String(s) => {
                for part in s.split('"').skip(1).step_by(2) {
                    named.insert(part.to_string());
                }
                if s.starts_with("margbus/") {
                    named.insert(s.clone()); // a topic as a key (the 3D panel's topics)
                }
                if let Some(t) = s.strip_prefix("frame:") {
                    named.insert(format!("frame {t}"));
                }
            }
            Msg::Array(a) => a.iter().for_each(|x| walk(x, named)),
            Msg::Object(o) => o.iter().for_each(|(k, x)| {
                walk(&Msg::String(k.clone()), named);
                walk(x, named)
            }),
            _ => {}
        }
    }
    walk(&layout["configById"], &mut named);
    let topics: Vec<&String> = named.iter().filter(|s| s.starts_with("margbus/")).collect();
    assert!(topics.len() >= 3, "{named:?}");
    for t in topics {
        assert!(
            advertised.contains_key(t),
            "the layout names {t}, not advertised"
        );
    }
    assert!(named.contains(&format!("frame body_frd/{DEFAULT_FILTER}")));
}
