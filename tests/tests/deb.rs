//! The Debian package: `deploy/deb.sh amd64` builds it from the tested binary; its
//! contents are checked, dpkg unpacks it into a scratch root, and the binary runs from there.

use margbus_tests::*;
use std::path::PathBuf;
use std::process::Command;

fn run(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    assert!(
        o.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn the_deb_carries_the_binary_units_configs_and_udev_rule_and_runs_from_a_scratch_root() {
    let out = scratch("deb");
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    // the package of the machine the tests run on (arm64 under the aarch64 CI run)
    let arch = match std::env::consts::ARCH {
        "aarch64" => "arm64",
        _ => "amd64",
    };
    let deb = run(Command::new("bash")
        .arg(repo.join("deploy/deb.sh"))
        .args([arch, out.to_str().unwrap()])
        .env("MARGBUS_BIN", bin("margbus")));
    let deb = PathBuf::from(deb.trim());
    assert!(
        deb.ends_with(format!("margbus_0.1.0_{arch}.deb")),
        "{}",
        deb.display()
    );
    let list = run(Command::new("dpkg-deb").arg("-c").arg(&deb));
    for f in [
        "./usr/bin/margbus",
        "./etc/margbus/ingest.toml",
        "./etc/margbus/estimator.toml",
        "./etc/margbus/logger.toml",
        "./etc/margbus/controller.toml",
        "./etc/margbus/ingest-icm42688.toml",
        "./lib/systemd/system/margbus-ingest.service",
        "./lib/systemd/system/margbus-estimator.service",
        "./lib/systemd/system/margbus.target",
        "./lib/udev/rules.d/90-margbus-iio.rules",
        "./usr/share/man/man1/margbus.1.gz",
        "./usr/share/man/man1/margbus-ingest.1.gz",
        "./usr/share/man/man1/margbus-estimator.1.gz",
        "./usr/share/bash-completion/completions/margbus",
        "./usr/share/doc/margbus/copyright",
        "./usr/share/doc/margbus/changelog.Debian.gz",
    ] {
        assert!(list.lines().any(|l| l.ends_with(f)), "{f} missing:\n{list}");
    }
    let field = |f: &str| run(Command::new("dpkg-deb").args(["-f"]).arg(&deb).arg(f));
    assert_eq!(field("Package").trim(), "margbus");
    // versioned, as dpkg-shlibdeps works them out
    let depends = field("Depends");
    assert!(depends.contains("libc6 (>= "), "{depends}");
    assert_eq!(field("Architecture").trim(), arch);
    let info = run(Command::new("dpkg-deb").args(["-I"]).arg(&deb));
    assert!(
        info.contains("conffiles") && info.contains("postinst"),
        "{info}"
    );
    let postinst = run(Command::new("dpkg-deb")
        .args(["-I"])
        .arg(&deb)
        .arg("postinst"));
    assert!(postinst.contains("adduser --system") && postinst.contains("margbus"));

    // unpacked by dpkg into a root of its own (configure would run postinst: not here)
    let root = out.join("root");
    std::fs::create_dir_all(root.join("var/lib/dpkg/info")).unwrap();
    std::fs::create_dir_all(root.join("var/lib/dpkg/updates")).unwrap();
    std::fs::write(root.join("var/lib/dpkg/status"), "").unwrap();
    run(Command::new("dpkg")
        .arg(format!("--root={}", root.display()))
        // the host's dpkg under the aarch64 run: the scratch root takes the arm64 package
        .args(["--force-depends", "--force-architecture", "--unpack"])
        .arg(&deb));
    let st = run(Command::new("dpkg")
        .arg(format!("--root={}", root.display()))
        .args(["-s", "margbus"]));
    assert!(st.contains("Status: install ok unpacked"), "{st}");
    let v = run(Command::new(root.join("usr/bin/margbus")).arg("--version"));
    assert_eq!(v.trim(), "margbus 0.1.0");
    // the manual describes the process's own options, not the launcher's stub
    let page =
        run(Command::new("zcat").arg(root.join("usr/share/man/man1/margbus-estimator.1.gz")));
    assert!(
        page.contains(".TH margbus-estimator 1") && page.contains("\\-\\-filter\\-params"),
        "{page}"
    );
    // every unit runs the packaged binary with a packaged configuration
    for u in ["ingest", "estimator", "logger", "controller"] {
        let unit =
            std::fs::read_to_string(root.join(format!("lib/systemd/system/margbus-{u}.service")))
                .unwrap();
        let exec = format!("ExecStart=/usr/bin/margbus {u} --config /etc/margbus/{u}.toml");
        assert!(
            unit.contains(&exec) && unit.contains("User=margbus"),
            "{unit}"
        );
        assert!(root.join(format!("etc/margbus/{u}.toml.dpkg-new")).exists());
    }
    let _ = std::fs::remove_dir_all(&out);
}
