//! The command lines of the logger and the controller: help, and bad values refused with exit
//! code 2. (Also makes `cargo test` build both binaries, which tests/ runs.)

use std::process::Command;

const LOGGER: &str = env!("CARGO_BIN_EXE_margbus-logger");
const CONTROLLER: &str = env!("CARGO_BIN_EXE_margbus-controller");

#[test]
fn both_print_help() {
    for (bin, word) in [(LOGGER, "--attitude"), (CONTROLLER, "--stale-ms")] {
        let out = Command::new(bin).arg("--help").output().unwrap();
        assert!(out.status.success());
        assert!(String::from_utf8_lossy(&out.stdout).contains(word));
    }
}

#[test]
fn bad_controller_values_are_refused_with_exit_code_2() {
    for args in [
        &["--stale-ms", "0"][..],
        &["--setpoint-rpy-deg", "1,2"],
        &["--kp", "x"],
    ] {
        let out = Command::new(CONTROLLER).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn the_controller_law_pushes_back_toward_the_setpoint() {
    use margbus_consumers::controller::pd_torque;
    // rolled right by 10 deg about body x: the torque about x is negative (roll back)
    let h = (5f64.to_radians()).sin_cos();
    let q = [h.1, h.0, 0.0, 0.0];
    let t = pd_torque([1.0, 0.0, 0.0, 0.0], q, [0.0; 3], 4.0, 0.5);
    assert!(
        t[0] < 0.0 && t[1].abs() < 1e-12 && t[2].abs() < 1e-12,
        "{t:?}"
    );
    // the same attitude written as -q gives the same torque
    let t2 = pd_torque([1.0, 0.0, 0.0, 0.0], q.map(|v| -v), [0.0; 3], 4.0, 0.5);
    assert_eq!(t, t2);
    // a rate about z is damped
    let t3 = pd_torque(
        [1.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        4.0,
        0.5,
    );
    assert!(t3[2] < 0.0);
}
