//! iceoryx2's own tools see a running margbus demo: `iox2 service list`, `iox2 service
//! details` and `iox2 service subscribe` (iceoryx2-cli 0.10.0, installed by
//! `tests/clients/iox2.sh` if missing), from the demo's output directory, where the demo
//! writes the iceoryx2 configuration of its domain.

use margbus_tests::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `iox2 ARGS` run in `dir` (its `config/iceoryx2.toml` names the domain): stdout.
fn run(iox2: &Path, dir: &Path, args: &[&str]) -> String {
    // iox2 finds its subcommands (iox2-service) beside itself or on PATH
    let path = format!(
        "{}:{}",
        iox2.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let o = run_ok(
        Command::new(iox2)
            .args(args)
            .current_dir(dir)
            .env("PATH", path),
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn iox2_lists_the_services_of_a_running_demo_and_counts_its_rate() {
    let iox2 = iox2();
    let (dom, out) = (domain("iox2"), scratch("iox2"));
    let _clean = DomainGuard(dom.clone());
    // a Proc: killed if the test fails before the demo ends
    let demo = Proc {
        name: "margbus demo".into(),
        child: margbus_runtime::child::Child::spawn(
            "margbus demo",
            Command::new(bin("margbus"))
                .args(["demo", "--seconds", "10", "--domain", &dom, "--out"])
                .arg(&out)
                .stdout(Stdio::null())
                .stderr(Stdio::piped()),
        )
        .unwrap(),
    };
    let t = Instant::now();
    let att = format!("margbus/attitude/{DEFAULT_FILTER}");
    let wanted = ["margbus/marg", att.as_str(), "margbus/actuator"];
    // the demo is up: every service exists and its five processes are alive (slow under
    // emulation, so a generous start-up wait, not a timing check)
    let list = loop {
        std::thread::sleep(Duration::from_millis(300));
        if out.join("config/iceoryx2.toml").exists() {
            let l = run(&iox2, &out, &["service", "list"]);
            let all = wanted
                .iter()
                .all(|s| l.contains(&format!("PublishSubscribe(\"{s}\")")));
            if all && margbus_runtime::alive_nodes(&dom).unwrap_or(0) >= 5 {
                break l;
            }
        }
        assert!(
            t.elapsed() < Duration::from_secs(40),
            "the demo's services never appeared"
        );
    };
    // the ingest, the last to start, is publishing
    std::thread::sleep(Duration::from_millis(1000));
    for s in wanted {
        assert!(
            list.contains(&format!("PublishSubscribe(\"{s}\")")),
            "{list}"
        );
        assert!(list.contains(&format!("Event(\"{s}\")")), "{list}");
    }
    let details = run(&iox2, &out, &["service", "details", "margbus/marg"]);
    for want in [
        "margbus::MargSample::v1",
        "margbus.payload_version",
        "body=FRD,nav=NED,q=body_to_nav,scalar_first",
    ] {
        assert!(details.contains(want), "{want} not in {details}");
    }
    // the attitude's rate, as iox2 sees it: 1 s of subscription at 2 kHz
    let sub = run(
        &iox2,
        &out,
        &[
            "service",
            "subscribe",
            &att,
            "--timeout",
            "1000",
            "--format",
            "JSON",
        ],
    );
    let n = sub.matches("\"payload_len\"").count();
    eprintln!("iox2 service subscribe {att}: {n} samples in 1 s");
    assert!(n > 1000, "{n} samples in 1 s from a 2 kHz topic");
    demo.wait_clean(Duration::from_secs(30));
    assert_domain_clean(&dom);
}
