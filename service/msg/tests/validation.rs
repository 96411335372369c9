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

#[test]
fn the_recorded_iceoryx2_version_is_the_one_in_cargo_lock() {
    let lock = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock"))
        .expect("Cargo.lock at the workspace root");
    let at = lock
        .find("name = \"iceoryx2\"\n")
        .expect("iceoryx2 in Cargo.lock");
    let version = lock[at..]
        .lines()
        .nth(1)
        .and_then(|l| l.strip_prefix("version = \""))
        .and_then(|l| l.strip_suffix('"'))
        .expect("a version line");
    assert_eq!(version, margbus_msg::ICEORYX2_VERSION);
}

/// Cases per fuzz property: 2000 by default (CI); `bench/fuzz.sh` runs 10^6.
fn fuzz_cases() -> u32 {
    std::env::var("MARGBUS_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

/// A payload made of arbitrary bytes, as a buggy or hostile publisher could send.
fn from_bytes<T: Copy>(b: &[u8]) -> T {
    assert_eq!(b.len(), std::mem::size_of::<T>());
    // SAFETY: the payloads are plain numbers: every bit pattern is a valid value.
    unsafe { std::ptr::read_unaligned(b.as_ptr() as *const T) }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(fuzz_cases()))]

    /// Any bytes as an Attitude: the validator never panics, and what it accepts is finite
    /// and unit.
    #[test]
    fn fuzz_attitude_bytes_accepted_only_when_finite_and_unit(
        raw in proptest::collection::vec(proptest::num::u8::ANY, 128..=128),
        prev in 0u64..1000,
    ) {
        let mut v = Validator::default();
        let _ = v.attitude(&attitude(prev, [1.0, 0.0, 0.0, 0.0]));
        let a: Attitude = from_bytes(&raw);
        if v.attitude(&a).is_ok() {
            let q = a.q_body_to_ned;
            let n2: f64 = q.iter().map(|x| x * x).sum();
            proptest::prop_assert!(q.iter().all(|x| x.is_finite()));
            proptest::prop_assert!((n2 - 1.0).abs() <= 1e-6);
            proptest::prop_assert!(a.seq > prev || (a.seq == 0 && prev > 0));
        }
        proptest::prop_assert_eq!(v.received, 2);
    }

    /// Any bytes as a MargSample: never a panic; only a sequence number that moves forward
    /// (or a stream start) is accepted, and every refusal is counted.
    #[test]
    fn fuzz_sample_bytes_are_checked_by_sequence(
        raw in proptest::collection::vec(proptest::num::u8::ANY, 144..=144),
        prev in 0u64..1000,
    ) {
        let mut v = Validator::default();
        let _ = v.marg(&sample(prev, true));
        let s: MargSample = from_bytes(&raw);
        let ok = v.marg(&s).is_ok();
        let start = s.validity & validity::STREAM_START != 0;
        proptest::prop_assert_eq!(ok, start || s.seq > prev || (s.seq == 0 && prev > 0));
        proptest::prop_assert_eq!(v.rejected() + v.accepted, 2);
    }
}
