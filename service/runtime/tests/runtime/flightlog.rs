//! The flight log's records and descriptor.

use margbus_msg::MargSample;
use margbus_runtime::flightlog::*;
use prost::Message;
use prost_types::FileDescriptorSet;

#[test]
fn a_sample_survives_the_record_bit_for_bit_nan_included() {
    let s = MargSample {
        seq: 7,
        t_sample_ns: 123_456_789,
        t_publish_ns: 123_500_000,
        period_ns: 500_000,
        gyro_rad_s: [0.1, -1e-300, f64::MIN_POSITIVE],
        specific_force_m_s2: [9.81, 0.0, -0.0],
        mag_ut: [f64::NAN; 3],
        truth_q_body_to_ned: [1.0, 0.0, 0.0, 0.0],
        validity: 0b1011,
        reserved: 0,
    };
    let bytes = MargRecord::from_sample(&s).encode_to_vec();
    let back = MargRecord::decode(&bytes[..]).unwrap().to_sample().unwrap();
    let bits = |s: &MargSample| {
        [s.gyro_rad_s, s.specific_force_m_s2, s.mag_ut]
            .concat()
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&s), bits(&back));
    assert_eq!(
        (s.seq, s.t_sample_ns, s.validity),
        (back.seq, back.t_sample_ns, back.validity)
    );
}

#[test]
fn the_descriptor_names_both_messages_with_the_structs_field_numbers() {
    let set = FileDescriptorSet::decode(&file_descriptor_set()[..]).unwrap();
    let f = &set.file[0];
    let names: Vec<_> = f.message_type.iter().map(|m| m.name()).collect();
    assert_eq!(names, ["MargSample", "Attitude"]);
    assert_eq!(format!("{}.{}", f.package(), names[0]), MARG_SCHEMA);
    assert_eq!(format!("{}.{}", f.package(), names[1]), ATTITUDE_SCHEMA);
    // the Attitude struct encodes `input_stale` (the last field) with tag 16
    let r = AttitudeRecord {
        input_stale: true,
        ..Default::default()
    };
    assert_eq!(r.encode_to_vec(), [0x80, 0x01, 1]); // key (16 << 3 | varint) as a varint, then true
    let last = f.message_type[1].field.last().unwrap();
    assert_eq!((last.name(), last.number()), ("input_stale", 16));
}

#[test]
fn a_file_that_is_not_mcap_is_refused_by_name() {
    let p = std::env::temp_dir().join(format!("margbus-notmcap-{}.mcap", std::process::id()));
    std::fs::write(&p, b"t_s,gx\n").unwrap();
    let e = read_samples(&p).err().unwrap().to_string();
    std::fs::remove_file(&p).unwrap();
    assert!(e.contains("not an MCAP file"), "{e}");
}
