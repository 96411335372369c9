//! Another local user can neither read nor inject. iceoryx2 keeps a domain's
//! segments and sockets under its root path (`/tmp/iceoryx2`, mode 0750) and `/dev/shm` with
//! mode 0600 for the user that created them. A process of another, unprivileged uid must be
//! refused both subscribing to `margbus/marg` and publishing on `margbus/attitude/afcf`, with
//! an error that says why.
//!
//! Needs root (to create the user and switch to it): CI runs as root. Run as anyone else,
//! this test says it did not run and passes; set MARGBUS_REQUIRE_ROOT_TESTS=1 to make that a
//! failure instead.

use margbus_tests::*;
use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::CommandExt;
use std::process::Command;
use std::time::Duration;

const USER: &str = "margbus-other";

/// uid/gid of the unprivileged test user, creating it if needed.
fn other_user() -> (u32, u32) {
    let id = |flag: &str| -> Option<u32> {
        let o = Command::new("id").args([flag, USER]).output().ok()?;
        String::from_utf8_lossy(&o.stdout).trim().parse().ok()
    };
    if id("-u").is_none() {
        let st = Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                USER,
            ])
            .status()
            .expect("useradd runs");
        assert!(st.success(), "useradd {USER} failed");
    }
    (id("-u").expect("uid"), id("-g").expect("gid"))
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// Runs a margbus binary as the other user; returns (success, stderr). The binary is copied
/// to a world-readable place first: the build tree may sit in root's private directories.
/// (std's `uid()` also drops root's supplementary groups before `setuid`.)
fn run_as_other(name: &str, args: &[&str], uid: u32, gid: u32) -> (bool, String) {
    let dir = scratch(&format!("other-{name}"));
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    let exe = dir.join(name);
    std::fs::copy(bin(name), &exe).unwrap();
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut c = Command::new(&exe);
    c.current_dir(&dir);
    c.args(args).uid(uid).gid(gid);
    // ETXTBSY: a test on another thread forked while the copy was open for writing, and
    // that child holds the descriptor until it execs, a moment later
    let mut tries = 0;
    let o = loop {
        match c.output() {
            Err(e) if e.raw_os_error() == Some(libc::ETXTBSY) && tries < 100 => {
                tries += 1;
                std::thread::sleep(Duration::from_millis(20));
            }
            r => break r.expect("spawn as the other user"),
        }
    };
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

#[test]
fn another_user_can_neither_subscribe_nor_publish() {
    if !is_root() {
        assert!(
            std::env::var("MARGBUS_REQUIRE_ROOT_TESTS").is_err(),
            "this test needs root (it creates a user and switches to it)"
        );
        eprintln!("another_user_can_neither_subscribe_nor_publish: NOT RUN (needs root)");
        return;
    }
    let (uid, gid) = other_user();
    assert_ne!(uid, 0);
    let dom = domain("other");
    let _clean = DomainGuard(dom.clone());
    let est = start_line(&dom, "margbus-estimator --report-every-s 0");
    let ingest = start_line(&dom, "margbus-ingest sim");
    std::thread::sleep(Duration::from_millis(200));

    // what the owner created is private to it
    let files = margbus_runtime::domain_resources(&dom);
    assert!(!files.is_empty());
    for f in &files {
        let md = std::fs::metadata(f).unwrap();
        let mode = md.permissions().mode() & 0o777;
        let counter = f.to_string_lossy().ends_with(".global_mgmt");
        // iceoryx2's 16-byte node counter is created world-accessible by design; it carries
        // no samples. Everything else must be owner-only.
        if !counter {
            assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
        }
    }

    // subscribe to margbus/marg (the logger does exactly that first; it makes its --out
    // directory before, as the other user, so that goes too)
    let out = std::env::temp_dir().join(format!("margbus-other-logger-{}", std::process::id()));
    let (ok, err) = run_as_other(
        "margbus-logger",
        &["--csv", "--domain", &dom, "--out", out.to_str().unwrap()],
        uid,
        gid,
    );
    let _ = std::fs::remove_dir_all(&out);
    assert!(!ok, "another user subscribed to margbus/marg");
    assert!(
        err.contains("ermission denied") || err.contains("InsufficientPermissions"),
        "the denial does not say why: {err}"
    );
    assert!(err.contains("same service user"), "no hint in: {err}");
    // publish on margbus/attitude/afcf (an estimator of the same name)
    let (ok, err) = run_as_other(
        "margbus-estimator",
        &["--domain", &dom, "--name", "afcf", "--seconds", "1"],
        uid,
        gid,
    );
    assert!(!ok, "another user published on margbus/attitude/afcf");
    assert!(err.contains("same service user"), "no hint in: {err}");

    ingest.stop();
    est.stop();
    assert_domain_clean(&dom);
}
