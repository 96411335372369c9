//! `margbus-bridge` between two iceoryx2 domains standing for two hosts, over Zenoh on
//! loopback, with a subscriber margbus did not write (Python `eclipse-zenoh`): every
//! attitude sent at the configured rate arrives, in order, bit for bit; a killed peer and a
//! restarted one are both survived.

use margbus_runtime::summary::Bridge;
use margbus_tests::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// `attitude_<name>.csv` as raw rows keyed by seq: `source_seq,t_s,qw,qx,qy,qz,flags`.
fn rows(p: &Path) -> Vec<(u64, Vec<String>)> {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| {
            let f: Vec<String> = l.split(',').map(str::to_string).collect();
            (f[0].parse().unwrap(), f[1..].to_vec())
        })
        .collect()
}

/// Indices where a stream of seqs does not go on by `step`.
fn breaks(seqs: &[u64], step: u64) -> Vec<usize> {
    (1..seqs.len())
        .filter(|&i| seqs[i] != seqs[i - 1] + step)
        .collect()
}

#[test]
fn two_hosts_bridged_over_zenoh_get_every_attitude_in_order_and_survive_a_peer_restart() {
    let (board, ground) = (domain("zboard"), domain("zground"));
    let _clean = (DomainGuard(board.clone()), DomainGuard(ground.clone()));
    let out = scratch("bridge");
    let dir = |d: &str| {
        let p = out.join(d);
        std::fs::create_dir_all(&p).unwrap();
        p
    };
    let (a_dir, b_dir) = (dir("board"), dir("ground"));
    let port = free_tcp_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let att = format!("attitude/{DEFAULT_FILTER}");

    let est = start(
        "margbus-estimator",
        &["--domain", &board, "--report-every-s", "0"],
    );
    let log_a = start(
        "margbus-logger",
        &[
            "--csv",
            "--domain",
            &board,
            "--attitude",
            DEFAULT_FILTER,
            "--out",
            a_dir.to_str().unwrap(),
        ],
    );
    let board_bridge = |run: &str| {
        start(
            "margbus-bridge",
            &[
                "--domain",
                &board,
                "--host",
                "board",
                "--listen",
                &endpoint,
                "--no-multicast-scouting",
                "--export",
                &format!("{att}@100"),
                "--out",
                dir(run).to_str().unwrap(),
            ],
        )
    };
    let ground_bridge = || {
        start(
            "margbus-bridge",
            &[
                "--domain",
                &ground,
                "--host",
                "ground",
                "--connect",
                &endpoint,
                "--no-multicast-scouting",
                "--import",
                &format!("board/{att}"),
                "--out",
                b_dir.to_str().unwrap(),
            ],
        )
    };
    let bridge_a1 = board_bridge("board-bridge-1");
    let bridge_b1 = ground_bridge();
    let log_b = start(
        "margbus-logger",
        &[
            "--csv",
            "--domain",
            &ground,
            "--attitude",
            DEFAULT_FILTER,
            "--out",
            b_dir.to_str().unwrap(),
        ],
    );
    let py_file = out.join("zenoh_rx.jsonl");
    let mut py = Command::new(clients_python());
    py.arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("clients/zenoh_rx.py"))
        .args(["--connect", &endpoint])
        .args(["--key", &format!("margbus/board/{att}")])
        .arg("--out")
        .arg(&py_file);
    let py = start_cmd("zenoh_rx.py", py);
    // the links are up before the first sample
    std::thread::sleep(Duration::from_millis(1000));
    let ingest = start(
        "margbus-ingest",
        &["--domain", &board, "--wait-subscribers", "2", "sim"],
    );
    let sec = |s: f64| std::thread::sleep(Duration::from_secs_f64(s));
    sec(2.0);
    // the ground peer dies without a word, and comes back
    bridge_b1.kill9();
    sec(1.0);
    let bridge_b2 = ground_bridge();
    sec(2.0);
    // the board's bridge stops, and comes back: the ground side reconnects by itself
    let a1_err = bridge_a1.stop();
    sec(1.0);
    let bridge_a2 = board_bridge("board-bridge-2");
    sec(2.5);
    ingest.stop();
    sec(0.3);
    let py_err = py.stop();
    let a2_err = bridge_a2.stop();
    let b2_err = bridge_b2.stop();
    log_b.stop();
    log_a.stop();
    est.stop();
    assert_domain_clean(&board);
    assert_domain_clean(&ground);

    let csv = format!("attitude_{DEFAULT_FILTER}.csv");
    let sent: HashMap<u64, Vec<String>> = rows(&a_dir.join(&csv)).into_iter().collect();
    let got = rows(&b_dir.join(&csv));
    let seqs: Vec<u64> = got.iter().map(|r| r.0).collect();
    // 2 kHz decimated to 100 Hz on the sample clock: the attitude of every 20th sample (in
    // attitude seqs a stall of the ingest shifts that by one: the estimator's stale-input
    // report takes a seq, and the bridge skips it, as it has its sample's time)
    let samples: Vec<u64> = got.iter().map(|r| r.1[0].parse().unwrap()).collect();
    let br = breaks(&samples, 20);
    eprintln!(
        "ground received {} attitudes, seq {:?}..{:?}, breaks (samples) at {:?}",
        seqs.len(),
        seqs.first(),
        seqs.last(),
        br.iter()
            .map(|&i| (samples[i - 1], samples[i]))
            .collect::<Vec<_>>()
    );
    assert!(
        seqs.windows(2).all(|w| w[0] < w[1]),
        "out of order: {seqs:?}"
    );
    // two outages (ground killed; board restarted), and nothing lost between them
    assert_eq!(
        br.len(),
        2,
        "breaks {br:?} in {samples:?}\n{a1_err}\n{a2_err}\n{b2_err}"
    );
    let segments = [&seqs[..br[0]], &seqs[br[0]..br[1]], &seqs[br[1]..]];
    for (i, s) in segments.iter().enumerate() {
        assert!(s.len() >= 80, "segment {i}: {} attitudes ({s:?})", s.len());
    }
    // intact: each one is the board's, field for field (shortest round-trip decimals)
    for (seq, r) in &got {
        let a = sent
            .get(seq)
            .unwrap_or_else(|| panic!("ground has seq {seq} the board never logged"));
        assert_eq!(&r[0], &a[0], "source_seq of {seq}");
        assert_eq!(&r[2..], &a[2..], "q and flags of {seq}");
    }
    let b: Bridge = summary(&b_dir, "");
    let imp = &b.imports[0];
    assert!(imp.refused.is_empty(), "{imp:?}");
    assert_eq!(imp.publish_errors, 0);
    let a2: Bridge = summary(&out.join("board-bridge-2"), "");
    assert_eq!(a2.exports[0].send_errors, 0, "{a2:?}");

    // the foreign subscriber, connected to the board all along, decodes every attitude
    let py_rows: Vec<serde_json::Value> = read_json_lines(&py_file);
    let py_seqs: Vec<u64> = py_rows.iter().map(|r| r["seq"].as_u64().unwrap()).collect();
    let py_samples: Vec<u64> = py_rows
        .iter()
        .map(|r| r["source_seq"].as_u64().unwrap())
        .collect();
    let pbr = breaks(&py_samples, 20);
    eprintln!(
        "python received {}, breaks {pbr:?}: {py_err}",
        py_seqs.len()
    );
    assert_eq!(
        pbr.len(),
        1,
        "one outage (the board's restart): {py_seqs:?}"
    );
    assert!(
        py_seqs.len() - pbr[0] >= 80,
        "python resumed after the board's restart: {py_seqs:?}"
    );
    for r in &py_rows {
        assert_eq!(r["_attrs"]["margbus.payload_version"], "1");
        assert_eq!(r["_attrs"]["margbus.type"], "margbus::Attitude::v1");
        assert_eq!(r["_attrs"]["margbus.frame"], margbus_msg::FRAME);
        assert!(
            r["_encoding"]
                .as_str()
                .unwrap()
                .ends_with("margbus::Attitude::v1"),
            "{}",
            r["_encoding"]
        );
        assert_eq!(r["estimator"], DEFAULT_FILTER);
        let seq = r["seq"].as_u64().unwrap();
        let a = &sent[&seq];
        assert_eq!(
            r["source_seq"].as_u64().unwrap(),
            a[0].parse::<u64>().unwrap()
        );
        // the bytes themselves (a JSON float need not parse back to the same f64)
        let raw: Vec<u8> = (0..r["_len"].as_u64().unwrap() as usize)
            .map(|i| {
                u8::from_str_radix(&r["_hex"].as_str().unwrap()[2 * i..2 * i + 2], 16).unwrap()
            })
            .collect();
        assert_eq!(raw.len(), 128);
        let q: Vec<f64> = (0..4)
            .map(|i| f64::from_le_bytes(raw[48 + 8 * i..56 + 8 * i].try_into().unwrap()))
            .collect();
        let qa: Vec<f64> = (2..6).map(|i| a[i].parse().unwrap()).collect();
        assert_eq!(q, qa, "q of {seq}");
        assert_eq!(r["flags"].as_u64().unwrap(), a[6].parse::<u64>().unwrap());
    }
    // latency through the bridge (one clock on loopback)
    let lat: Vec<u64> = {
        let mut v: Vec<u64> = py_rows
            .iter()
            .map(|r| r["_t_ns"].as_u64().unwrap() - r["t_publish_ns"].as_u64().unwrap())
            .collect();
        v.sort();
        v
    };
    eprintln!(
        "estimator publish -> python: p50 {} us, p99 {} us; -> ground republish: {:?}",
        lat[lat.len() / 2] / 1000,
        lat[lat.len() * 99 / 100] / 1000,
        imp.latency_ns
    );
}
