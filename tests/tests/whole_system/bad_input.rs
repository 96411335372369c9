//! Bad input from any source: a publisher in this test process feeds a real
//! estimator process NaN, ±inf, zero vectors, 1e30, saturated axes, timestamps that go back or
//! jump by seconds, duplicated and skipped sequence numbers. Every attitude it publishes is
//! finite and unit, what it rejected is flagged and counted, and it keeps running: clean
//! samples afterwards give valid attitudes again.

use margbus_filters::Flags;
use margbus_msg::{attitude_flags, validity, Attitude, MargSample};
use margbus_runtime::now_ns;
use margbus_runtime::summary::Estimator;
use margbus_tests::*;
use std::time::Duration;

const G: f64 = 9.81;
const PERIOD: u64 = 500_000;

fn level(seq: u64, t: u64) -> MargSample {
    MargSample {
        seq,
        t_sample_ns: t,
        t_publish_ns: 0,
        period_ns: PERIOD,
        gyro_rad_s: [0.001, -0.002, 0.0005],
        specific_force_m_s2: [0.0, 0.0, -G],
        mag_ut: [20.0, 0.0, 45.0],
        truth_q_body_to_ned: [f64::NAN; 4],
        validity: validity::GYRO | validity::ACCEL | validity::MAG,
        reserved: 0,
    }
}

/// The hostile part of the stream, as (seq, t_sample_ns, sample) edits of a level sample.
fn garbage(seq0: u64, t0: u64) -> Vec<MargSample> {
    let mut v = Vec::new();
    let (mut seq, mut t) = (seq0, t0);
    let mut push = |f: &dyn Fn(&mut MargSample), dseq: i64, dt: i64| {
        seq = (seq as i64 + dseq) as u64;
        t = (t as i64 + dt) as u64;
        let mut s = level(seq, t);
        f(&mut s);
        v.push(s);
    };
    let p = PERIOD as i64;
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    for _ in 0..3 {
        push(&|s| s.gyro_rad_s = [nan, 0.0, 0.0], 1, p);
        push(&|s| s.specific_force_m_s2 = [nan; 3], 1, p);
        push(&|s| s.mag_ut = [0.0, nan, 0.0], 1, p);
        push(&|s| s.gyro_rad_s = [inf, -inf, 0.0], 1, p);
        push(&|s| s.specific_force_m_s2 = [inf, 0.0, -inf], 1, p);
        push(&|s| s.mag_ut = [-inf; 3], 1, p);
        push(&|s| s.specific_force_m_s2 = [0.0; 3], 1, p);
        push(&|s| s.mag_ut = [0.0; 3], 1, p);
        push(&|s| s.gyro_rad_s = [1e30, -1e30, 1e30], 1, p);
        push(&|s| s.specific_force_m_s2 = [1e30, 1e30, -1e30], 1, p);
        push(&|s| s.mag_ut = [1e30, 0.0, 1e30], 1, p);
        // saturated axes: a ±2000 °/s gyro and ±16 g accelerometer at their rails
        push(&|s| s.gyro_rad_s = [34.9, -34.9, 34.9], 1, p);
        push(&|s| s.specific_force_m_s2 = [156.9, -156.9, -156.9], 1, p);
        push(&|s| s.mag_ut = [4900.0, -4900.0, 4900.0], 1, p);
        // time: backwards, a 3 s jump, zero dt
        push(&|_| {}, 1, -5 * p);
        push(&|_| {}, 1, 3_000_000_000);
        push(&|_| {}, 1, 0);
        // sequence: duplicated, then skipped by 10
        push(&|_| {}, 0, p);
        push(&|_| {}, 0, p);
        push(&|_| {}, 10, p);
        // all at once
        push(
            &|s| {
                s.gyro_rad_s = [nan, inf, 1e30];
                s.specific_force_m_s2 = [0.0, -inf, nan];
                s.mag_ut = [1e300, -1e300, 0.0];
            },
            1,
            p,
        );
        push(&|_| {}, 1, p);
    }
    v
}

#[test]
fn garbage_samples_never_produce_a_bad_attitude_and_the_estimator_recovers() {
    let (dom, out) = (domain("bad"), scratch("bad"));
    let est = start_line(
        &dom,
        &format!(
            "margbus-estimator --report-every-s 0 --out {} --input-timeout-ms 0",
            out.display()
        ),
    );
    let node = margbus_msg::node(&dom, "bad-input-test").unwrap();
    let marg = margbus_msg::open_marg(&node).unwrap();
    let publisher = marg.publisher().unwrap();
    let notifier = marg.notifier().unwrap();
    let att = margbus_msg::open_attitude(&node, DEFAULT_FILTER).unwrap();
    let sub = att.subscriber().unwrap();

    let mut stream: Vec<MargSample> = Vec::new();
    let t0 = now_ns();
    for k in 0..400 {
        stream.push(level(k, t0 + k * PERIOD));
    }
    stream[0].validity |= validity::STREAM_START;
    let last = *stream.last().unwrap();
    stream.extend(garbage(last.seq, last.t_sample_ns));
    let last = *stream.last().unwrap();
    for k in 1..=400 {
        stream.push(level(last.seq + k, last.t_sample_ns + k * PERIOD));
    }

    let mut got: Vec<Attitude> = Vec::new();
    let drain = |got: &mut Vec<Attitude>| {
        while let Ok(Some(a)) = sub.receive() {
            got.push(*a.payload());
        }
    };
    for s in &stream {
        let mut s = *s;
        s.t_publish_ns = now_ns();
        publisher
            .loan_uninit()
            .unwrap()
            .write_payload(s)
            .send()
            .unwrap();
        let _ = notifier.notify_with_custom_event_id(margbus_msg::sample_event());
        std::thread::sleep(Duration::from_micros(300));
        drain(&mut got);
    }
    std::thread::sleep(Duration::from_millis(200));
    drain(&mut got);
    let err = est.stop();
    // this process's ports and node first: the domain must be empty before the check
    drop((sub, publisher, notifier, marg, att));
    drop(node);
    assert_domain_clean(&dom);

    // the estimator answered every sample it accepted; the duplicates are the refused ones
    let e: Estimator = summary(&out, DEFAULT_FILTER);
    let dup = 3 * 2;
    assert_eq!(e.samples_received as usize, stream.len(), "{e:?}");
    assert_eq!(e.rejected_samples, dup, "{e:?}\n{err}");
    assert_eq!(got.len(), stream.len() - dup as usize, "{e:?}");
    // never a non-finite or non-unit quaternion
    for a in &got {
        let q = a.q_body_to_ned;
        let n2: f64 = q.iter().map(|v| v * v).sum();
        assert!(
            q.iter().all(|v| v.is_finite()) && (n2 - 1.0).abs() < 1e-9,
            "{a:?}"
        );
        assert!(a.rate_rad_s.iter().all(|v| v.is_finite()), "{a:?}");
    }
    // what was rejected is flagged: each kind of bad sensor input shows up
    let any = |bit: Flags| got.iter().any(|a| a.flags & bit.0 != 0);
    for (bit, what) in [
        (Flags::GYRO_INVALID, "gyro invalid"),
        (Flags::ACC_INVALID, "accelerometer invalid"),
        (Flags::MAG_INVALID, "magnetometer invalid"),
        (Flags::REJECTED_DT, "dt rejected"),
        (Flags::REINIT, "re-initialised after a long gap"),
    ] {
        assert!(any(bit), "no attitude flagged {what}");
    }
    // the skipped seq numbers were counted as a gap
    assert!(e.sequence_gaps >= 27, "{e:?}");
    // and it recovered: the clean tail is valid, level, and not flagged
    let tail = &got[got.len() - 100..];
    for a in tail {
        assert!(a.flags & attitude_flags::ATTITUDE_VALID != 0, "{a:?}");
        let q = margbus_filters::Quat::from_array(a.q_body_to_ned);
        let [roll, pitch, _] = q.to_euler();
        assert!(
            roll.abs().to_degrees() < 1.0 && pitch.abs().to_degrees() < 1.0,
            "not level again: roll {roll}, pitch {pitch}"
        );
    }
}
