//! Receive-side validation counts what it rejects and never fails the reader.

use margbus_msg::{attitude_flags, validity, Attitude, MargSample, Reject, Validator};

fn sample(seq: u64, start: bool) -> MargSample {
    MargSample {
        seq,
        t_sample_ns: seq * 500_000,
        t_publish_ns: 0,
        period_ns: 500_000,
        gyro_rad_s: [f64::NAN; 3],
        specific_force_m_s2: [0.0; 3],
        mag_ut: [0.0; 3],
        truth_q_body_to_ned: [f64::NAN; 4],
        validity: if start { validity::STREAM_START } else { 0 },
        reserved: 0,
    }
}

fn attitude(seq: u64, q: [f64; 4]) -> Attitude {
    Attitude {
        seq,
        source_seq: seq,
        t_sample_ns: 0,
        t_sample_publish_ns: 0,
        t_receive_ns: 0,
        t_publish_ns: 0,
        q_body_to_ned: q,
        rate_rad_s: [0.0; 3],
        flags: attitude_flags::ATTITUDE_VALID,
        compute_ns: 0,
        estimator: margbus_msg::estimator_field("afcf"),
    }
}

#[test]
fn gaps_restarts_and_duplicates_are_counted() {
    let mut v = Validator::default();
    assert_eq!(v.marg(&sample(0, true)), Ok(true));
    assert_eq!(v.marg(&sample(1, false)), Ok(false));
    assert_eq!(v.marg(&sample(5, false)), Ok(false)); // 2, 3, 4 missing
    assert_eq!(v.marg(&sample(5, false)), Err(Reject::SeqNotIncreasing));
    assert_eq!(v.marg(&sample(0, true)), Ok(true)); // a restarted ingest
    assert_eq!(
        (v.gaps, v.rejected_seq, v.restarts, v.accepted),
        (3, 1, 1, 4)
    );
}

#[test]
fn a_non_finite_or_non_unit_attitude_is_rejected() {
    let mut v = Validator::default();
    assert!(v.attitude(&attitude(0, [1.0, 0.0, 0.0, 0.0])).is_ok());
    assert_eq!(
        v.attitude(&attitude(1, [f64::NAN, 0.0, 0.0, 0.0])),
        Err(Reject::NonFinite)
    );
    assert_eq!(
        v.attitude(&attitude(2, [0.5, 0.0, 0.0, 0.0])),
        Err(Reject::NotUnit)
    );
    assert!(v.attitude(&attitude(3, [0.0, 1.0, 0.0, 0.0])).is_ok());
    assert_eq!((v.rejected(), v.accepted, v.gaps), (2, 2, 2));
}

#[test]
fn payloads_have_a_fixed_layout() {
    assert_eq!(core::mem::size_of::<MargSample>(), 144);
    assert_eq!(core::mem::size_of::<Attitude>(), 128);
    assert_eq!(core::mem::align_of::<MargSample>(), 8);
    assert_eq!(attitude(0, [1.0, 0.0, 0.0, 0.0]).estimator_name(), "afcf");
}
