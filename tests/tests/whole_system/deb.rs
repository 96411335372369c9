//! The Debian packages: `deploy/deb.sh` builds margbus, margbus-network and their -dbgsym
//! packages from the tested executables; their contents are checked, dpkg unpacks them into
//! a scratch root, and the executables run from there. (Installed by apt on a booted system
//! with systemd: tests/tests/system.rs.)

use margbus_tests::*;
use std::path::{Path, PathBuf};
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

/// Does this executable hold code of `krate` (its symbols' mangled paths start with it)?
fn links(exe: &Path, krate: &str) -> bool {
    // (as text, so that std's substring search does the scanning, not a loop of this crate:
    // the test harness is built without optimisation)
    let bytes = std::fs::read(exe).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    let name = format!("{}{krate}", krate.len());
    // legacy mangling `_ZN5zenoh…` and `…$LT$zenoh..…` (a trait impl), `$LT$zenoh_config..`
    // (a sub-crate), v0 `…C<hash>_5zenoh…`
    [
        format!("N{name}"),
        format!("_{name}"),
        format!("$LT${krate}.."),
        format!("$LT${krate}_"),
    ]
    .iter()
    .any(|n| text.contains(n.as_str()))
}

struct Debs {
    out: Scratch,
    arch: &'static str,
    paths: Vec<PathBuf>,
}

impl Debs {
    fn get(&self, pkg: &str) -> &Path {
        let file = format!("{pkg}_0.1.0_{}.deb", self.arch);
        self.paths
            .iter()
            .find(|p| p.ends_with(&file))
            .unwrap_or_else(|| panic!("no {file} in {:?}", self.paths))
    }
    fn field(&self, pkg: &str, f: &str) -> String {
        run(Command::new("dpkg-deb").arg("-f").arg(self.get(pkg)).arg(f))
            .trim()
            .to_string()
    }
    fn list(&self, pkg: &str) -> String {
        run(Command::new("dpkg-deb").arg("-c").arg(self.get(pkg)))
    }
}

fn build() -> Debs {
    let out = scratch("deb");
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    // the packages of the machine the tests run on (arm64 under the aarch64 CI run)
    let arch = match std::env::consts::ARCH {
        "aarch64" => "arm64",
        _ => "amd64",
    };
    let dir = bin("margbus").parent().unwrap().to_path_buf();
    let printed = run(Command::new("bash")
        .arg(repo.join("deploy/deb.sh"))
        .args([arch, out.to_str().unwrap()])
        .env("MARGBUS_BIN_DIR", &dir)
        .env("MARGBUS_DOCS_BIN_DIR", &dir));
    let paths = printed.lines().map(PathBuf::from).collect();
    Debs { out, arch, paths }
}

#[test]
fn the_packages_carry_the_executables_units_configs_manuals_and_debug_symbols_and_run_from_a_scratch_root(
) {
    let debs = build();
    let core = debs.list("margbus");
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
        "./lib/systemd/system/margbus-.service.d/10-sandbox.conf",
        "./usr/lib/tmpfiles.d/margbus.conf",
        "./lib/udev/rules.d/90-margbus-iio.rules",
        "./usr/share/man/man1/margbus.1.gz",
        "./usr/share/man/man1/margbus-ingest.1.gz",
        "./usr/share/man/man1/margbus-estimator.1.gz",
        "./usr/share/bash-completion/completions/margbus",
        "./usr/share/doc/margbus/copyright",
        "./usr/share/doc/margbus/changelog.Debian.gz",
    ] {
        assert!(core.lines().any(|l| l.ends_with(f)), "{f} missing:\n{core}");
    }
    let net = debs.list("margbus-network");
    for b in ["bridge", "mavlink", "viz"] {
        for f in [
            format!("./usr/bin/margbus-{b}"),
            format!("./etc/margbus/{b}.toml"),
            format!("./lib/systemd/system/margbus-{b}.service"),
            format!("./usr/share/man/man1/margbus-{b}.1.gz"),
            format!("./usr/share/bash-completion/completions/margbus-{b}"),
        ] {
            assert!(net.lines().any(|l| l.ends_with(&f)), "{f} missing:\n{net}");
            assert!(!core.lines().any(|l| l.ends_with(&f)), "{f} in margbus");
        }
    }
    // the network edge's code is in the network package's executables only
    let margbus = bin("margbus");
    for krate in ["zenoh", "mavlink", "foxglove"] {
        assert!(!links(&margbus, krate), "margbus links {krate}");
    }
    assert!(links(&bin("margbus-bridge"), "zenoh"));
    assert!(links(&bin("margbus-mavlink"), "mavlink"));
    assert!(links(&bin("margbus-viz"), "foxglove"));

    assert_eq!(debs.field("margbus", "Package"), "margbus");
    // versioned, as dpkg-shlibdeps works them out
    let depends = debs.field("margbus", "Depends");
    assert!(depends.contains("libc6 (>= "), "{depends}");
    assert!(debs
        .field("margbus-network", "Depends")
        .contains("margbus (= 0.1.0)"));
    assert_eq!(debs.field("margbus", "Architecture"), debs.arch);
    let info = run(Command::new("dpkg-deb")
        .args(["-I"])
        .arg(debs.get("margbus")));
    assert!(
        info.contains("conffiles") && info.contains("postinst") && info.contains("postrm"),
        "{info}"
    );
    let script = |s: &str| {
        run(Command::new("dpkg-deb")
            .args(["-I"])
            .arg(debs.get("margbus"))
            .arg(s))
    };
    assert!(script("postinst").contains("adduser --system"));
    assert!(script("postrm").contains("deluser --system"));

    // unpacked by dpkg into a root of its own (configure would run postinst: not here)
    let root = debs.out.join("root");
    std::fs::create_dir_all(root.join("var/lib/dpkg/info")).unwrap();
    std::fs::create_dir_all(root.join("var/lib/dpkg/updates")).unwrap();
    std::fs::write(root.join("var/lib/dpkg/status"), "").unwrap();
    for p in [
        "margbus",
        "margbus-network",
        "margbus-dbgsym",
        "margbus-network-dbgsym",
    ] {
        run(Command::new("dpkg")
            .arg(format!("--root={}", root.display()))
            // the host's dpkg under the aarch64 run: the scratch root takes the arm64 package
            .args(["--force-depends", "--force-architecture", "--unpack"])
            .arg(debs.get(p)));
        let st = run(Command::new("dpkg")
            .arg(format!("--root={}", root.display()))
            .args(["-s", p]));
        assert!(st.contains("Status: install ok unpacked"), "{st}");
    }
    let v = run(Command::new(root.join("usr/bin/margbus")).arg("--version"));
    assert_eq!(v.trim(), "margbus 0.1.0");
    // the manual describes the process's own options, not the launcher's stub
    let page = |name: &str| {
        run(Command::new("zcat").arg(root.join(format!("usr/share/man/man1/{name}.1.gz"))))
    };
    let est = page("margbus-estimator");
    assert!(
        est.contains(".TH margbus-estimator 1") && est.contains("\\-\\-filter\\-params"),
        "{est}"
    );
    let mav = page("margbus-mavlink");
    assert!(
        mav.contains(".TH margbus-mavlink 1") && mav.contains("\\-\\-target"),
        "{mav}"
    );
    // every unit runs a packaged executable with a packaged configuration, in the shared
    // sandbox (its user is set there)
    let sandbox =
        std::fs::read_to_string(root.join("lib/systemd/system/margbus-.service.d/10-sandbox.conf"))
            .unwrap();
    assert!(sandbox.contains("User=margbus") && sandbox.contains("NoNewPrivileges=yes"));
    for u in [
        "ingest",
        "estimator",
        "logger",
        "controller",
        "bridge",
        "mavlink",
        "viz",
    ] {
        let unit =
            std::fs::read_to_string(root.join(format!("lib/systemd/system/margbus-{u}.service")))
                .unwrap();
        let exe = if ["bridge", "mavlink", "viz"].contains(&u) {
            format!("/usr/bin/margbus-{u}")
        } else {
            format!("/usr/bin/margbus {u}")
        };
        let exec = format!("ExecStart={exe} --config /etc/margbus/{u}.toml");
        assert!(unit.contains(&exec), "{unit}");
        assert!(root.join(format!("etc/margbus/{u}.toml.dpkg-new")).exists());
    }
    // each stripped executable's build id names its debug file in a -dbgsym package
    let mut ids = Vec::new();
    for (exe, pkg) in [
        ("margbus", "margbus-dbgsym"),
        ("margbus-bridge", "margbus-network-dbgsym"),
        ("margbus-mavlink", "margbus-network-dbgsym"),
        ("margbus-viz", "margbus-network-dbgsym"),
    ] {
        let notes = run(Command::new("readelf")
            .arg("-n")
            .arg(root.join("usr/bin").join(exe)));
        let id = notes
            .lines()
            .find_map(|l| l.trim().strip_prefix("Build ID: "))
            .unwrap_or_else(|| panic!("{exe}: no build id:\n{notes}"))
            .to_string();
        let debug = root.join(format!(
            "usr/lib/debug/.build-id/{}/{}.debug",
            &id[..2],
            &id[2..]
        ));
        assert!(debug.exists(), "{}", debug.display());
        assert!(debs.field(pkg, "Build-Ids").contains(&id));
        ids.push(id);
        let syms = run(Command::new("readelf")
            .arg("-S")
            .arg(root.join("usr/bin").join(exe)));
        assert!(!syms.contains(".symtab"), "{exe} is not stripped");
    }
    assert_eq!(debs.field("margbus-dbgsym", "Depends"), "margbus (= 0.1.0)");
    let _ = std::fs::remove_dir_all(&debs.out);
}
