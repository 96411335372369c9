//! Packs `../shared/data/golden/golden_100hz.csv` (inputs and the reference AFCF quaternion of
//! each row) into little-endian f64s for the firmware to include, and hands the linker the
//! memory map.
use std::io::Write;
use std::path::PathBuf;

fn main() {
    let here = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let data = std::env::var("MARGBUS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| here.join("../../../shared/data"));
    let csv = data.join("golden/golden_100hz.csv");
    println!("cargo:rerun-if-changed={}", csv.display());
    println!("cargo:rerun-if-changed=memory.x");
    let text = std::fs::read_to_string(&csv)
        .unwrap_or_else(|e| panic!("{}: {e} (set MARGBUS_DATA)", csv.display()));
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| {
        head.iter()
            .position(|h| *h == n)
            .unwrap_or_else(|| panic!("no {n}"))
    };
    let cols: Vec<usize> = [
        "gx", "gy", "gz", "fx", "fy", "fz", "hx", "hy", "hz", "afcf_q0", "afcf_q1", "afcf_q2",
        "afcf_q3",
    ]
    .iter()
    .map(|n| col(n))
    .collect();
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    let mut f = std::fs::File::create(out.join("golden.bin")).unwrap();
    for l in lines {
        let v: Vec<&str> = l.split(',').collect();
        for &c in &cols {
            let x: f64 = v[c].parse().unwrap();
            f.write_all(&x.to_le_bytes()).unwrap();
        }
    }
    std::fs::copy(here.join("memory.x"), out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg=-Tmemory.x");
}
