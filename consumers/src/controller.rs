//! margbus-controller: a PD attitude-hold stub on one attitude service.
//!
//! Each valid attitude produces a torque demand `−Kp·2·sign(w)·v(q_sp* ⊗ q) − Kd·ω` on
//! `margbus/actuator`. The controller is in one of three declared states:
//! `waiting` (no attitude it may act on yet), `active`, and `failsafe`. It leaves `waiting` on
//! the first valid attitude whose tilt is settled (the filter's `TILT_SETTLED`; `--engage valid`
//! takes the first valid one, for a filter that keeps no such evidence). Once active, a valid
//! attitude is enough: an estimator restarted in flight is valid from its first sample, and a
//! controller held in failsafe for the seconds its tilt takes to settle would be worse. It
//! enters failsafe when the last valid attitude is older than `--stale-ms` (default 20 ms) or
//! arrives flagged invalid or stale. In failsafe it commands zero torque, and it returns to
//! `active` on the next fresh valid attitude.
//! It measures the attitude age and the end-to-end latency (sensor timestamp → controller receive).

use clap::{Parser, ValueEnum};
use margbus_filters::Quat;
use margbus_msg::{ActuatorCommand, Attitude};
use margbus_runtime::node::{Common, Node, Wake};
use margbus_runtime::stats::Stage;
use margbus_runtime::summary;
pub use margbus_runtime::wait::Mode;
use margbus_runtime::wait::Waiter;
use margbus_runtime::{now_ns, Error};
use std::ops::ControlFlow;
use std::time::Duration;

/// PD attitude hold with a staleness failsafe
#[derive(Parser, Debug)]
#[command(name = "margbus-controller")]
pub struct Cli {
    #[command(flatten)]
    pub common: Common,
    /// The attitude service to follow (estimator name).
    #[arg(long, default_value = "afcf-plus")]
    pub attitude: String,
    /// Attitude older than this (ms) puts the controller in failsafe.
    #[arg(long, default_value_t = 20.0)]
    pub stale_ms: f64,
    /// Setpoint roll, pitch, yaw in degrees.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,0,0",
        allow_hyphen_values = true
    )]
    pub setpoint_rpy_deg: Vec<f64>,
    #[arg(long, default_value_t = 4.0)]
    pub kp: f64,
    #[arg(long, default_value_t = 0.5)]
    pub kd: f64,
    /// How to wait for the next attitude (`margbus_runtime::wait`).
    #[arg(long, value_enum, default_value_t = Mode::Event)]
    pub mode: Mode,
    /// Loop rate of `timer` mode.
    #[arg(long, default_value_t = 2000.0)]
    pub rate_hz: f64,
    /// What the first attitude acted on must have: `tilt-settled` (the filter's own evidence
    /// says the tilt is within about a degree) or `valid` (any valid attitude).
    #[arg(long, value_enum, default_value_t = Engage::TiltSettled)]
    pub engage: Engage,
    /// Pin to this CPU id (keep a polling controller off the estimator's core).
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// What the controller waits for before it first acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engage {
    /// A valid attitude with `TILT_SETTLED` set.
    TiltSettled,
    /// Any valid attitude.
    Valid,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Waiting = 0,
    Active = 1,
    Failsafe = 2,
}

/// PD torque toward `sp` (body → NED setpoint) from attitude `q` and body rate `w`.
pub fn pd_torque(sp: [f64; 4], q: [f64; 4], w: [f64; 3], kp: f64, kd: f64) -> [f64; 3] {
    let e = Quat::from_array(sp)
        .conj()
        .mul(&Quat::from_array(q))
        .to_array();
    let s = if e[0] < 0.0 { -2.0 } else { 2.0 };
    [
        -kp * s * e[1] - kd * w[0],
        -kp * s * e[2] - kd * w[1],
        -kp * s * e[3] - kd * w[2],
    ]
}

/// The declared state, with the time spent in failsafe.
struct Tracker {
    state: State,
    since_ns: u64,
    failsafe_ns: u64,
    entries: u64,
}

impl Tracker {
    fn new(now: u64) -> Self {
        Tracker {
            state: State::Waiting,
            since_ns: now,
            failsafe_ns: 0,
            entries: 0,
        }
    }

    fn set(&mut self, s: State, now: u64) {
        if self.state == State::Failsafe {
            self.failsafe_ns += now - self.since_ns;
        }
        if s != self.state {
            if s == State::Failsafe {
                self.entries += 1;
            }
            eprintln!("margbus-controller: {:?} -> {:?}", self.state, s);
        }
        self.state = s;
        self.since_ns = now;
    }
}

/// The filter says its tilt has settled (`TILT_SETTLED`).
fn settled(a: &Attitude) -> bool {
    a.flags & margbus_msg::attitude_flags::TILT_SETTLED != 0
}

pub fn run(cli: Cli) -> Result<(), Error> {
    if cli.setpoint_rpy_deg.len() != 3 {
        let v = format!("{:?}", cli.setpoint_rpy_deg);
        return Err(Error::value(
            "--setpoint-rpy-deg",
            v,
            "three values: roll,pitch,yaw",
        ));
    }
    if !(cli.rate_hz > 0.0 && cli.rate_hz <= 100_000.0) {
        return Err(Error::value(
            "--rate-hz",
            cli.rate_hz,
            "must be in (0, 100000]",
        ));
    }
    if !(cli.stale_ms > 0.0 && cli.stale_ms.is_finite()) {
        return Err(Error::value("--stale-ms", cli.stale_ms, "must be > 0"));
    }
    let d = std::f64::consts::PI / 180.0;
    let [r, p, y] = [0, 1, 2].map(|i| cli.setpoint_rpy_deg[i] * d);
    let sp = Quat::from_euler(r, p, y).to_array();
    let rt = margbus_runtime::rt::setup(
        "margbus-controller",
        margbus_runtime::rt::Request {
            cpu: cli.cpu,
            ..Default::default()
        },
    );
    let node = Node::open("margbus-controller", &cli.common)?;
    let stale_ns = (cli.stale_ms * 1e6) as u64;
    let poll = Duration::from_nanos((stale_ns / 4).clamp(100_000, 5_000_000));
    let waiter = Waiter::new(cli.mode, cli.rate_hz, now_ns(), poll);
    let mut att = node.input(node.attitude(&cli.attitude)?, Wake::Waiter(waiter), 0)?;
    let mut act = node.output(node.actuator()?)?;

    let mut st = Tracker::new(now_ns());
    let mut last_valid_pub: Option<u64> = None;
    let (mut received, mut commands, mut unsettled) = (0u64, 0u64, 0u64);
    let mut age = Stage::new("attitude age at use");
    let mut hop = Stage::new("attitude publish -> controller");
    let mut e2e = Stage::new("end to end");
    let mut cmd_seq = 0u64;
    let mut command = |source_seq, torque_cmd, state: State| {
        let sent = act.send(|t_publish_ns| ActuatorCommand {
            seq: cmd_seq,
            source_seq,
            t_publish_ns,
            torque_cmd,
            state: state as u32,
            reserved: 0,
        });
        cmd_seq += u64::from(sent.is_some());
        sent.is_some()
    };
    node.run(&mut att, |att, _tick| {
        let mut newest: Option<Attitude> = None;
        att.drain(|r| {
            let a = r.sample;
            received += 1;
            if st.state == State::Waiting && cli.engage == Engage::TiltSettled && !settled(&a) {
                // every valid attitude it waits through, not one per wake: a slow host drains
                // several per wake
                unsettled += u64::from(a.is_valid());
            }
            hop.record(r.t_receive_ns.saturating_sub(a.t_publish_ns));
            if a.t_sample_ns <= r.t_receive_ns && r.t_receive_ns - a.t_sample_ns < 10_000_000_000 {
                e2e.record(r.t_receive_ns - a.t_sample_ns);
            }
            newest = Some(a);
        });
        let now = now_ns();
        if let Some(a) = newest {
            let engaged = st.state != State::Waiting || cli.engage == Engage::Valid || settled(&a);
            if a.is_valid() && engaged {
                last_valid_pub = Some(a.t_publish_ns);
                age.record(now.saturating_sub(a.t_publish_ns));
                st.set(State::Active, now);
                let torque = pd_torque(sp, a.q_body_to_ned, a.rate_rad_s, cli.kp, cli.kd);
                commands += u64::from(command(a.source_seq, torque, State::Active));
            } else if st.state == State::Active {
                st.set(State::Failsafe, now);
            }
        }
        if st.state == State::Active
            && last_valid_pub.is_some_and(|t| now.saturating_sub(t) > stale_ns)
        {
            st.set(State::Failsafe, now);
            command(u64::MAX, [0.0; 3], State::Failsafe);
        }
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;
    st.set(st.state, now_ns()); // close the current interval
    let (failsafe_ns, failsafe_entries, state) = (st.failsafe_ns, st.entries, st.state);
    let summary = summary::Controller {
        attitude: cli.attitude.clone(),
        attitudes_received: received,
        commands_published: commands,
        engage: cli
            .engage
            .to_possible_value()
            .map(|v| v.get_name().to_owned())
            .unwrap_or_default(),
        waited_unsettled: unsettled,
        sequence_gaps: att.validator.gaps,
        rejected: att.validator.rejected(),
        failsafe_ms: failsafe_ns as f64 / 1e6,
        failsafe_entries,
        final_state: format!("{state:?}").to_lowercase(),
        mode: cli.mode.name().into(),
        wait: att.waiter().and_then(Waiter::summary),
        cpu: node.cpu(),
        realtime: rt,
        // every stage, also one that recorded nothing (the age, before it engaged)
        latency_ns: [&hop, &e2e, &age]
            .into_iter()
            .map(|s| (s.key(), s.summary()))
            .collect(),
    };
    eprintln!(
        "margbus-controller: {received} attitudes, {:.1} ms in failsafe ({failsafe_entries} entries)",
        failsafe_ns as f64 / 1e6
    );
    node.histograms("", [&hop, &e2e])?;
    node.histograms(
        "controller_",
        att.waiter().into_iter().flat_map(Waiter::stages),
    )?;
    node.summary(&summary, "")
}
