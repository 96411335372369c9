//! The hybrid wait's predictor: locks on to a stream and keeps or regains its phase.

use margbus_runtime::wait::*;

const P: u64 = 500_000;

/// A deterministic one-sided jitter (0..80 µs), like a writer's wake-ups.
fn jitter(k: u64) -> u64 {
    let mut x = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (x ^ (x >> 31)) % 80_000
}

fn locked_at_2khz() -> Predictor {
    let mut p = Predictor::new(HybridParams::default());
    for k in 0..40 {
        p.observe(k * P, k);
    }
    assert!(p.locked());
    p
}

#[test]
fn predicts_a_jittery_2khz_stream_within_its_jitter() {
    let mut p = Predictor::new(HybridParams::default());
    assert!(p.window().is_none());
    let t0 = 1_000_000_000u64;
    for k in 0..2000 {
        p.observe(t0 + k * P + jitter(k), k);
    }
    assert!(p.locked());
    assert!(
        (p.period_ns() - P as f64).abs() < 500.0,
        "{}",
        p.period_ns()
    );
    let due = t0 + 2000 * P;
    assert!(
        (p.next_ns() - due as f64).abs() < 80_000.0,
        "{}",
        p.next_ns()
    );
    let (wake, give_up) = p.window().unwrap();
    assert!(wake <= p.next_ns() as u64 && give_up > p.next_ns() as u64);
}

#[test]
fn missing_samples_are_skipped_without_losing_the_phase() {
    let mut p = Predictor::new(HybridParams::default());
    let t0 = 5_000_000u64;
    for k in (0..400).filter(|k| k % 7 != 3 && !(100..103).contains(k)) {
        p.observe(t0 + k * P, k);
    }
    assert!(p.locked());
    assert_eq!(p.acquisitions, 1);
    assert!(p.missing >= 50, "{}", p.missing);
    assert!((p.next_ns() - (t0 + 400 * P) as f64).abs() < 5_000.0);
}

#[test]
fn a_late_sample_is_not_taken_for_the_next_one() {
    let mut p = Predictor::new(HybridParams::default());
    for k in 0..100 {
        // every tenth sample 300 µs late: more than half a period
        let late = if k % 10 == 5 { 300_000 } else { 0 };
        p.observe(k * P + late, k);
    }
    assert_eq!(p.acquisitions, 1);
    assert_eq!(p.missing, 0);
    assert!((p.next_ns() - (100 * P) as f64).abs() < 20_000.0);
}

#[test]
fn the_backlog_after_a_stall_keeps_the_lock() {
    let mut p = locked_at_2khz();
    // a 5 ms stall: samples 40..=50 all go out at its end, then the grid resumes
    let end = 50 * P + 20_000;
    for k in 40..=50 {
        p.observe(end + (k - 40) * 2_000, k);
    }
    for k in 51..100 {
        p.observe(k * P + jitter(k) / 8, k);
    }
    assert_eq!(p.acquisitions, 1);
    assert!((p.next_ns() - (100 * P) as f64).abs() < 20_000.0);
}

#[test]
fn a_period_acquired_wrong_is_measured_again() {
    // the writer publishes in bursts while the predictor acquires, then steadily
    let mut p = Predictor::new(HybridParams::default());
    for k in 0..33u64 {
        p.observe(k * 340_000, k);
    }
    assert!((p.period_ns() - 340_000.0).abs() < 1_000.0);
    let t1 = 33 * 340_000;
    for k in 33..200u64 {
        p.observe(t1 + (k - 33) * P, k);
    }
    assert!(p.acquisitions >= 2, "{}", p.acquisitions);
    assert!(
        (p.period_ns() - P as f64).abs() < 1_000.0,
        "{}",
        p.period_ns()
    );
}

#[test]
fn a_restarted_writer_is_reacquired_at_its_new_phase() {
    let mut p = Predictor::new(HybridParams::default());
    for k in 0..100 {
        p.observe(10_000_000 + k * P, k);
    }
    // a new ingest: its sequence starts again, 0.34 periods off the old grid
    let t1 = 10_000_000 + 100 * P + 170_000;
    for k in 0..100 {
        p.observe(t1 + k * P, k);
    }
    assert_eq!(p.acquisitions, 2);
    assert!((p.next_ns() - (t1 + 100 * P) as f64).abs() < 5_000.0);
}

#[test]
fn a_phase_jump_within_one_sequence_is_reacquired() {
    let mut p = Predictor::new(HybridParams::default());
    for k in 0..100 {
        p.observe(10_000_000 + k * P, k);
    }
    // the same writer, its clock stepped by 200 µs (more than P/4)
    for k in 100..200 {
        p.observe(10_000_000 + k * P + 200_000, k);
    }
    assert_eq!(p.acquisitions, 2);
    let due = 10_000_000 + 200 * P + 200_000;
    assert!((p.next_ns() - due as f64).abs() < 5_000.0);
}

#[test]
fn a_100hz_replay_after_a_2khz_stream_gets_its_own_period() {
    let mut p = locked_at_2khz();
    let q = 10_000_000u64;
    let t1 = 100 * P + 3 * q;
    for k in 0..50 {
        p.observe(t1 + k * q, k);
    }
    assert!(
        (p.period_ns() - q as f64).abs() < 100.0,
        "{}",
        p.period_ns()
    );
    let (wake, give_up) = p.window().unwrap();
    assert!(wake < t1 + 50 * q && give_up > t1 + 50 * q);
}

#[test]
fn a_drifting_device_clock_is_followed() {
    // an IIO device 1 % slow that drifts a further 0.5 % over 20 s
    let mut p = Predictor::new(HybridParams::default());
    let mut t = 0f64;
    let mut worst: f64 = 0.0;
    for k in 0..40_000u64 {
        let period = P as f64 * (1.01 + 0.005 * k as f64 / 40_000.0);
        t += period;
        if let Some(e) = p.observe(t as u64 + jitter(k) / 4, k) {
            if k > 1000 {
                worst = worst.max(e.abs());
            }
        }
    }
    assert_eq!(p.acquisitions, 1);
    assert!(worst < 40_000.0, "phase error {worst} ns");
}

#[test]
fn the_lead_grows_when_wakes_are_late_and_stays_capped() {
    let mut p = locked_at_2khz();
    let start = p.lead_ns();
    for _ in 0..50 {
        p.wake_outcome(true);
    }
    assert!(p.lead_ns() > start);
    let cap = HybridParams::default().max_lead_fraction * P as f64;
    assert!(p.lead_ns() <= cap + 1.0);
    for _ in 0..100_000 {
        p.wake_outcome(false);
    }
    assert_eq!(p.lead_ns(), 0.0);
}

#[test]
fn the_lead_settles_at_the_late_fraction() {
    // wake lateness uniform in 0..100 µs, arrivals on time: with ε = 2 % the lead
    // settles near the 98th percentile of the lateness (under the cap, 125 µs)
    let mut p = Predictor::new(HybridParams {
        late_fraction: 0.02,
        ..HybridParams::default()
    });
    for k in 0..40 {
        p.observe(k * P, k);
    }
    let mut late_wakes = 0;
    for k in 0..200_000u64 {
        let late = jitter(k) as f64 * 100_000.0 / 80_000.0;
        let waiting = late > p.lead_ns();
        if k >= 100_000 && waiting {
            late_wakes += 1;
        }
        p.wake_outcome(waiting);
    }
    let frac = late_wakes as f64 / 100_000.0;
    assert!((0.01..0.04).contains(&frac), "{frac}");
}
