//! Latency stages: the `.counts` files of several runs merge into one histogram.

use margbus_runtime::stats::*;

#[test]
fn counts_files_merge_to_the_histogram_of_all_values() {
    let dir = std::env::temp_dir().join(format!("margbus-stats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (mut a, mut b, mut all) = (Stage::new("x"), Stage::new("x"), Stage::new("x"));
    for v in 1..5000u64 {
        let ns = v * v * 37 % 9_000_000 + 1;
        if v % 3 == 0 {
            a.record(ns)
        } else {
            b.record(ns)
        }
        all.record(ns);
    }
    a.write_hgrm(&dir.join("a.hgrm")).unwrap();
    b.write_hgrm(&dir.join("b.hgrm")).unwrap();
    let mut merged = Stage::read_counts("x", &dir.join("a.counts")).unwrap();
    merged.merge(&Stage::read_counts("x", &dir.join("b.counts")).unwrap());
    assert_eq!(merged.summary(), all.summary());
    std::fs::write(dir.join("bad.counts"), "12 x\n").unwrap();
    assert!(Stage::read_counts("x", &dir.join("bad.counts")).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}
