//! Reader for recordings in the `../shared/data` layout:
//!
//! `t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement`
//!
//! gyro rad/s, specific force m/s² (an axis pointing up reads about +9.81), field µT, all in the
//! sensor frame; ground truth rotates sensor → ENU (`NaN` where missing); `movement` is 0/1.
//! Columns are found by header name, so their order may differ and extra columns are ignored.
//! Every malformed line gives a [`CsvError`] naming the line, the column and what was wrong.

use margbus_filters::{Quat, Vec3};
use std::fmt;
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// The columns a recording must have, in the canonical order.
pub const COLUMNS: [&str; 15] = [
    "t_s", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "qw", "qx", "qy", "qz", "movement",
];

/// One sample of a recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub t_s: f64,
    pub gyro_rad_s: Vec3,
    pub accel_m_s2: Vec3,
    pub mag_ut: Vec3,
    /// Ground truth, sensor → ENU; `None` where any component is `NaN`.
    pub q_sensor_to_enu: Option<Quat>,
    /// The sample counts in error metrics.
    pub movement: bool,
}

/// A whole recording.
#[derive(Clone, Debug)]
pub struct Recording {
    pub path: PathBuf,
    pub rows: Vec<Row>,
}

/// What was wrong, where.
#[derive(Debug)]
pub struct CsvError {
    pub path: PathBuf,
    /// 1-based line number (the header is line 1); 0 when the file could not be read at all.
    pub line: usize,
    pub column: Option<String>,
    pub message: String,
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if let Some(c) = &self.column {
            write!(f, ": column `{c}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for CsvError {}

/// A streaming reader: one [`Row`] per data line, in order.
pub struct Reader<R> {
    input: R,
    path: PathBuf,
    index: [usize; 15],
    width: usize,
    line_no: usize,
    buf: String,
    last_t: f64,
    failed: bool,
}

impl<R: BufRead> Reader<R> {
    /// Reads and checks the header line.
    pub fn new(mut input: R, path: impl Into<PathBuf>) -> Result<Self, CsvError> {
        let path = path.into();
        let err = |line, column: Option<&str>, message: String| CsvError {
            path: path.clone(),
            line,
            column: column.map(str::to_string),
            message,
        };
        let mut header = String::new();
        match input.read_line(&mut header) {
            Ok(0) => return Err(err(1, None, "empty file: no header line".into())),
            Ok(_) => {}
            Err(e) => return Err(err(1, None, format!("cannot read: {e}"))),
        }
        let names: Vec<&str> = header
            .trim_end_matches(['\n', '\r'])
            .trim_start_matches('\u{feff}')
            .split(',')
            .map(str::trim)
            .collect();
        let mut index = [0usize; 15];
        for (k, want) in COLUMNS.iter().enumerate() {
            let found: Vec<usize> = (0..names.len()).filter(|&i| names[i] == *want).collect();
            match found.as_slice() {
                [i] => index[k] = *i,
                [] => {
                    return Err(err(
                        1,
                        Some(want),
                        format!(
                            "missing from the header (expected the columns {})",
                            COLUMNS.join(",")
                        ),
                    ))
                }
                _ => {
                    return Err(err(
                        1,
                        Some(want),
                        "appears more than once in the header".into(),
                    ))
                }
            }
        }
        Ok(Reader {
            input,
            path,
            index,
            width: names.len(),
            line_no: 1,
            buf: String::new(),
            last_t: f64::NEG_INFINITY,
            failed: false,
        })
    }

    fn error(&self, column: Option<&str>, message: String) -> CsvError {
        CsvError {
            path: self.path.clone(),
            line: self.line_no,
            column: column.map(str::to_string),
            message,
        }
    }

    fn parse_line(&mut self) -> Result<Row, CsvError> {
        let line = self.buf.trim_end_matches(['\n', '\r']);
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != self.width {
            return Err(self.error(
                None,
                format!("{} fields, the header has {}", fields.len(), self.width),
            ));
        }
        let mut v = [0f64; 15];
        for (k, name) in COLUMNS.iter().enumerate() {
            let s = fields[self.index[k]];
            if s.is_empty() {
                return Err(self.error(
                    Some(name),
                    "empty value (write NaN for a missing one)".into(),
                ));
            }
            v[k] = s
                .parse::<f64>()
                .map_err(|_| self.error(Some(name), format!("`{s}` is not a number")))?;
        }
        let t = v[0];
        if !t.is_finite() {
            return Err(self.error(Some("t_s"), format!("time must be finite, got `{t}`")));
        }
        if t < self.last_t {
            return Err(self.error(
                Some("t_s"),
                format!("time goes backwards: {t} after {}", self.last_t),
            ));
        }
        let movement = match v[14] {
            0.0 => false,
            1.0 => true,
            x => return Err(self.error(Some("movement"), format!("must be 0 or 1, got `{x}`"))),
        };
        let q = Quat::new(v[10], v[11], v[12], v[13]);
        let q_sensor_to_enu = if q.is_finite() {
            let n = q.norm();
            if (n - 1.0).abs() > 1e-3 {
                return Err(self.error(
                    Some("qw"),
                    format!("ground-truth quaternion is not unit (norm {n})"),
                ));
            }
            Some(q.scale(1.0 / n))
        } else {
            None
        };
        self.last_t = t;
        Ok(Row {
            t_s: t,
            gyro_rad_s: Vec3::new(v[1], v[2], v[3]),
            accel_m_s2: Vec3::new(v[4], v[5], v[6]),
            mag_ut: Vec3::new(v[7], v[8], v[9]),
            q_sensor_to_enu,
            movement,
        })
    }
}

impl<R: BufRead> Iterator for Reader<R> {
    type Item = Result<Row, CsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            self.buf.clear();
            self.line_no += 1;
            match self.input.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) if self.buf.trim().is_empty() => continue,
                Ok(_) => {
                    let r = self.parse_line();
                    self.failed = r.is_err();
                    return Some(r);
                }
                Err(e) => {
                    self.failed = true;
                    return Some(Err(self.error(None, format!("cannot read: {e}"))));
                }
            }
        }
    }
}

/// Opens a recording for streaming.
pub fn open(path: &Path) -> Result<Reader<std::io::BufReader<std::fs::File>>, CsvError> {
    let file = std::fs::File::open(path).map_err(|e| CsvError {
        path: path.to_path_buf(),
        line: 0,
        column: None,
        message: format!("cannot open: {e}"),
    })?;
    Reader::new(std::io::BufReader::new(file), path)
}

/// Reads a whole recording; an empty one (header only) is an error.
pub fn read_recording(path: &Path) -> Result<Recording, CsvError> {
    let rows = open(path)?.collect::<Result<Vec<_>, _>>()?;
    if rows.is_empty() {
        return Err(CsvError {
            path: path.to_path_buf(),
            line: 2,
            column: None,
            message: "no data rows after the header".into(),
        });
    }
    Ok(Recording {
        path: path.to_path_buf(),
        rows,
    })
}

/// Parses recording text held in memory (tests, fuzzing).
pub fn parse_str(text: &str, name: &str) -> Result<Vec<Row>, CsvError> {
    Reader::new(text.as_bytes(), name)?.collect()
}
