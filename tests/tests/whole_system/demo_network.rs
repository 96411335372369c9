//! `margbus demo --bridge --viz --mavlink`: the three network processes start with the
//! pipeline, each does its work, and the demo stops every one and leaves nothing behind.

use margbus_tests::*;
use std::process::Command;

#[test]
fn a_demo_with_bridge_viz_and_mavlink_runs_them_and_stops_them_all() {
    let (dom, out) = (domain("netdemo"), scratch("netdemo"));
    let _clean = DomainGuard(dom.clone());
    let (zp, wp, mp) = (free_tcp_port(), free_tcp_port(), free_tcp_port());
    let o = Command::new(bin("margbus"))
        .args(["demo", "--seconds", "4", "--domain", &dom])
        .args(["--bridge", &format!("tcp/127.0.0.1:{zp}")])
        .args(["--viz", &wp.to_string()])
        .args(["--mavlink", &format!("udpout:127.0.0.1:{mp}")])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_domain_clean(&dom);
    let bridge: margbus_runtime::summary::Bridge = summary(&out, "");
    let ex = &bridge.exports[0];
    // margbus/HOST/TOPIC, HOST this machine's name as one key chunk
    let host = ex
        .key
        .strip_prefix("margbus/")
        .and_then(|k| k.strip_suffix(&format!("/attitude/{DEFAULT_FILTER}")));
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
    let name = name.trim();
    let plain = |h: &str| {
        h.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    };
    assert!(
        host.is_some_and(|h| !h.is_empty() && plain(h)),
        "{}",
        ex.key
    );
    if plain(name) {
        assert_eq!(host, Some(name), "{}", ex.key);
    }
    // 4 s of samples at 2 kHz, decimated to 100 Hz on the sample clock: one in 20
    let (sent, got) = (ex.sent, ex.received);
    assert!(
        sent >= 300 && sent <= got / 20 + 2,
        "bridge sent {sent} of {got}"
    );
    // the latest attitude at most 50 times a second, for as long as the server ran
    let viz: margbus_runtime::summary::Viz = summary(&out, "");
    let shown = viz.sent[DEFAULT_FILTER] as f64;
    let up = viz.seconds;
    assert!(
        shown >= 150.0 && shown <= 50.0 * up + 1.0,
        "viz sent {shown} in {up} s at 50 Hz"
    );
    let mav: margbus_runtime::summary::Mavlink = summary(&out, "");
    assert!(mav.sent.ATTITUDE_QUATERNION > 100, "{mav:?}");
    // the demo says how to look at it with iceoryx2's tools
    assert!(err.contains("iox2 service list"), "{err}");
    let cfg = std::fs::read_to_string(out.join("config/iceoryx2.toml")).unwrap();
    assert!(cfg.contains(&format!("prefix = \"mb_{dom}_\"")), "{cfg}");
}
