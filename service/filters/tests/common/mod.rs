//! Shared helpers for the filter crate's tests: where `../shared/data` is, and a small CSV
//! table reader for the golden files (all-numeric, header row).
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::PathBuf;

/// `../shared/data` beside the project root (override with `MARGBUS_DATA`).
pub fn data_dir() -> PathBuf {
    if let Ok(d) = std::env::var("MARGBUS_DATA") {
        return PathBuf::from(d);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = root.join("../shared/data");
    assert!(
        dir.is_dir(),
        "shared data not found at {} (set MARGBUS_DATA)",
        dir.display()
    );
    dir
}

pub struct Table {
    pub cols: HashMap<String, usize>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub fn read(rel: &str) -> Table {
        let path = data_dir().join(rel);
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines.next().expect("header");
        let cols = header
            .split(',')
            .enumerate()
            .map(|(i, c)| (c.trim().to_string(), i))
            .collect();
        let rows = lines
            .filter(|l| !l.trim().is_empty())
            .enumerate()
            .map(|(n, l)| {
                l.split(',')
                    .map(|v| {
                        v.trim()
                            .parse::<f64>()
                            .unwrap_or_else(|_| panic!("{rel} row {n}: bad number {v:?}"))
                    })
                    .collect()
            })
            .collect();
        Table { cols, rows }
    }

    pub fn get(&self, row: usize, col: &str) -> f64 {
        self.rows[row][*self
            .cols
            .get(col)
            .unwrap_or_else(|| panic!("no column {col}"))]
    }

    pub fn vec3(&self, row: usize, c: [&str; 3]) -> margbus_filters::Vec3 {
        margbus_filters::Vec3::new(
            self.get(row, c[0]),
            self.get(row, c[1]),
            self.get(row, c[2]),
        )
    }

    pub fn quat(&self, row: usize, prefix: &str) -> margbus_filters::Quat {
        margbus_filters::Quat::new(
            self.get(row, &format!("{prefix}0")),
            self.get(row, &format!("{prefix}1")),
            self.get(row, &format!("{prefix}2")),
            self.get(row, &format!("{prefix}3")),
        )
    }
}

/// Largest component difference, sign included.
pub fn max_diff(a: &margbus_filters::Quat, b: &margbus_filters::Quat) -> f64 {
    let (a, b) = (a.to_array(), b.to_array());
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}
