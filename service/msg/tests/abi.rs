//! docs/ABI.md is the contract for plug-ins in any language: its tables must say exactly what
//! the Rust types are. Every offset, size, field name and type is computed here from the
//! types and compared with the document, so neither can move without the other.

use margbus_msg::{ActuatorCommand, Attitude, MargSample};
use std::mem::{align_of, offset_of, size_of};

fn doc() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/ABI.md"))
        .expect("docs/ABI.md")
}

/// `(offset, size, field, type)` rows of the table under the heading that starts with `head`.
fn table(doc: &str, head: &str) -> Vec<(usize, usize, String, String)> {
    let start = doc
        .find(&format!("## {head}"))
        .unwrap_or_else(|| panic!("no section `## {head}` in docs/ABI.md"));
    doc[start..]
        .lines()
        .skip(1)
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|l| {
            let c: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            Some((
                c[0].parse().ok()?,
                c[1].parse().ok()?,
                c[2].to_string(),
                c[3].to_string(),
            ))
        })
        .collect()
}

macro_rules! field {
    ($t:ty, $f:ident, $ty:literal) => {{
        let v: $t = unsafe { std::mem::zeroed() };
        (
            offset_of!($t, $f),
            std::mem::size_of_val(&v.$f),
            stringify!($f).to_string(),
            $ty.to_string(),
        )
    }};
}

#[test]
fn the_marg_sample_table_is_the_rust_layout() {
    let want = vec![
        field!(MargSample, seq, "u64"),
        field!(MargSample, t_sample_ns, "u64"),
        field!(MargSample, t_publish_ns, "u64"),
        field!(MargSample, period_ns, "u64"),
        field!(MargSample, gyro_rad_s, "[f64; 3]"),
        field!(MargSample, specific_force_m_s2, "[f64; 3]"),
        field!(MargSample, mag_ut, "[f64; 3]"),
        field!(MargSample, truth_q_body_to_ned, "[f64; 4]"),
        field!(MargSample, validity, "u32"),
        field!(MargSample, reserved, "u32"),
    ];
    let d = doc();
    assert_eq!(table(&d, "MargSample"), want);
    let (last_off, last_size, ..) = want.last().cloned().unwrap();
    assert_eq!(
        last_off + last_size,
        size_of::<MargSample>(),
        "no tail padding"
    );
    assert!(d.contains(&format!(
        "`margbus::MargSample::v1`, {} bytes, alignment {}",
        size_of::<MargSample>(),
        align_of::<MargSample>()
    )));
}

#[test]
fn the_attitude_table_is_the_rust_layout() {
    let want = vec![
        field!(Attitude, seq, "u64"),
        field!(Attitude, source_seq, "u64"),
        field!(Attitude, t_sample_ns, "u64"),
        field!(Attitude, t_sample_publish_ns, "u64"),
        field!(Attitude, t_receive_ns, "u64"),
        field!(Attitude, t_publish_ns, "u64"),
        field!(Attitude, q_body_to_ned, "[f64; 4]"),
        field!(Attitude, rate_rad_s, "[f64; 3]"),
        field!(Attitude, flags, "u32"),
        field!(Attitude, compute_ns, "u32"),
        field!(Attitude, estimator, "[u8; 16]"),
    ];
    let d = doc();
    assert_eq!(table(&d, "Attitude"), want);
    let (last_off, last_size, ..) = want.last().cloned().unwrap();
    assert_eq!(
        last_off + last_size,
        size_of::<Attitude>(),
        "no tail padding"
    );
    assert!(d.contains(&format!(
        "`margbus::Attitude::v1`, {} bytes, alignment {}",
        size_of::<Attitude>(),
        align_of::<Attitude>()
    )));
    assert!(d.contains(&format!(
        "`margbus::ActuatorCommand::v1`, {} bytes",
        size_of::<ActuatorCommand>()
    )));
}

#[test]
fn the_documented_constants_are_the_code_s() {
    use margbus_msg::{attitude_flags as af, validity as v};
    let d = doc();
    for (text, ok) in [
        (
            "0 `GYRO`, 1 `ACCEL`, 2 `MAG`",
            v::GYRO == 1 && v::ACCEL == 2 && v::MAG == 4,
        ),
        ("3\n`CALIBRATED`", v::CALIBRATED == 1 << 3),
        ("4 `TRUTH`", v::TRUTH == 1 << 4),
        ("5 `STREAM_START`", v::STREAM_START == 1 << 5),
        ("**18 `ATTITUDE_VALID`**", af::ATTITUDE_VALID == 1 << 18),
        ("**19 `HEADING_VALID`**", af::HEADING_VALID == 1 << 19),
        ("**20\n`TILT_SETTLED`**", af::TILT_SETTLED == 1 << 20),
        ("**21 `HEADING_SETTLED`**", af::HEADING_SETTLED == 1 << 21),
        ("24 `INPUT_STALE`", af::INPUT_STALE == 1 << 24),
        ("25 `STREAM_RESTART`", af::STREAM_RESTART == 1 << 25),
        ("26 `WARM_START`", af::WARM_START == 1 << 26),
    ] {
        assert!(d.contains(text), "docs/ABI.md lacks {text:?}");
        assert!(ok, "{text:?} is not the code's value");
    }
    let settings = [
        format!(
            "| subscriber max buffer size | {} |",
            margbus_msg::SUBSCRIBER_BUFFER
        ),
        format!(
            "| history size | {} on `margbus/marg`",
            margbus_msg::MARG_HISTORY
        ),
        format!(
            "| max subscribers / publishers / nodes | {} / {} / {} |",
            margbus_msg::MAX_SUBSCRIBERS,
            margbus_msg::MAX_PUBLISHERS,
            margbus_msg::MAX_NODES
        ),
        format!("**event id {}**", margbus_msg::EVENT_SAMPLE),
        format!(
            "| `{}` | `{}` |",
            margbus_msg::ATTR_PAYLOAD_VERSION,
            margbus_msg::PAYLOAD_VERSION
        ),
        format!(
            "| `{}` | `{}` |",
            margbus_msg::ATTR_FRAME,
            margbus_msg::FRAME
        ),
        format!("`{}`", margbus_msg::MARG_SERVICE),
    ];
    for s in settings {
        assert!(d.contains(&s), "docs/ABI.md lacks {s:?}");
    }
    // the type names a plug-in must use, as the Rust derive spells them
    // SAFETY: type_name only reads the derive's constant string.
    let names = unsafe {
        [
            (
                <MargSample as iceoryx2::prelude::ZeroCopySend>::type_name(),
                "margbus::MargSample::v1",
            ),
            (
                <Attitude as iceoryx2::prelude::ZeroCopySend>::type_name(),
                "margbus::Attitude::v1",
            ),
        ]
    };
    for (code, doc_name) in names {
        assert_eq!(code, doc_name);
    }
}
