//! The command lines of the logger and the controller: help, and bad values refused with exit
//! code 2.

#[macro_use]
#[path = "../../tests/common/cli.rs"]
mod cli;

command_line! {
    bin: env!("CARGO_BIN_EXE_margbus-controller"),
    help: &["--stale-ms"],
    first: &[],
    refused: &[
        (&["--stale-ms", "0"], "--stale-ms"),
        (&["--setpoint-rpy-deg", "1,2"], "--setpoint-rpy-deg"),
        (&["--kp", "x"], "--kp"),
    ],
}

#[test]
fn the_logger_prints_help() {
    cli::help_names(env!("CARGO_BIN_EXE_margbus-logger"), &["--attitude"]);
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
