//! One IIO device in a sysfs tree: finding it, its channels, and the buffered-capture set-up
//! of `Documentation/iio/iio_devbuf.rst` (the order of `tools/iio/iio_generic_buffer.c`),
//! with every value it changed put back when it is dropped.

use super::scan::{Layout, ScanType};
use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// What went wrong, and the file it went wrong on.
#[derive(Debug, Clone, PartialEq)]
pub struct IioError {
    pub file: PathBuf,
    pub message: String,
    /// The device is not (or no longer) there: with `--reopen` it is waited for.
    pub missing: bool,
}

impl IioError {
    pub fn new(file: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        IioError {
            file: file.into(),
            message: message.into(),
            missing: false,
        }
    }

    fn missing(file: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        IioError {
            missing: true,
            ..IioError::new(file, message)
        }
    }
}

impl fmt::Display for IioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file.display(), self.message)
    }
}

/// An attribute's value, trimmed; `None` when the file does not exist.
pub fn read_attr(path: &Path) -> Result<Option<String>, IioError> {
    match fs::read(path) {
        Ok(b) => Ok(Some(
            String::from_utf8_lossy(&b)
                .trim_end_matches(['\n', '\0'])
                .trim()
                .to_string(),
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(IioError::new(path, format!("cannot read: {e}"))),
    }
}

/// Writes an attribute that must exist (never creates one: a device that went away is not
/// re-created as plain files).
pub fn write_attr(path: &Path, value: &str) -> Result<(), IioError> {
    use std::io::Write;
    let mut f = OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(path)
        .map_err(|e| IioError::new(path, format!("cannot open for writing: {e}")))?;
    f.write_all(format!("{value}\n").as_bytes())
        .map_err(|e| IioError::new(path, format!("cannot write `{value}`: {e}")))
}

/// A device of the tree: `iio:deviceN`, its `name`, `label` and device-tree compatibles.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceInfo {
    pub id: String,
    pub dir: PathBuf,
    pub name: String,
    pub label: Option<String>,
    pub compatible: Vec<String>,
}

impl DeviceInfo {
    /// `DEV` names this device: its `iio:deviceN`, `name`, `label`, or one of its
    /// `of_node/compatible` strings (with or without the vendor prefix).
    pub fn matches(&self, spec: &str) -> bool {
        self.id == spec
            || self.name == spec
            || self.label.as_deref() == Some(spec)
            || self
                .compatible
                .iter()
                .any(|c| c == spec || c.split_once(',').is_some_and(|(_, part)| part == spec))
    }

    /// How it is shown: `iio:device2 (icm42688-gyro, label imu0)`.
    pub fn describe(&self) -> String {
        let mut s = format!("{} ({}", self.id, self.name);
        if let Some(l) = &self.label {
            s += &format!(", label {l}");
        }
        if let Some(c) = self.compatible.first() {
            s += &format!(", {c}");
        }
        s + ")"
    }
}

/// Every `iio:deviceN` under `sysfs`, in number order.
pub fn list_devices(sysfs: &Path) -> Result<Vec<DeviceInfo>, IioError> {
    let mut out = Vec::new();
    for id in names(sysfs, "cannot list IIO devices")? {
        let Some(n) = id.strip_prefix("iio:device") else {
            continue;
        };
        if n.parse::<u32>().is_err() {
            continue;
        }
        let dir = sysfs.join(&id);
        let Some(name) = read_attr(&dir.join("name"))? else {
            continue;
        };
        let label = read_attr(&dir.join("label"))?;
        let compatible = fs::read(dir.join("of_node/compatible"))
            .map(|b| {
                b.split(|&c| c == 0)
                    .filter(|s| !s.is_empty())
                    .map(|s| String::from_utf8_lossy(s).to_string())
                    .collect()
            })
            .unwrap_or_default();
        out.push(DeviceInfo {
            id,
            dir,
            name,
            label,
            compatible,
        });
    }
    out.sort_by_key(|d| {
        d.id["iio:device".len()..]
            .parse::<u32>()
            .unwrap_or(u32::MAX)
    });
    Ok(out)
}

/// The one device `spec` names. Missing or ambiguous: an error that lists what is there.
pub fn find(sysfs: &Path, spec: &str) -> Result<DeviceInfo, IioError> {
    let all = list_devices(sysfs)?;
    let hits: Vec<&DeviceInfo> = all.iter().filter(|d| d.matches(spec)).collect();
    match hits.as_slice() {
        [one] => Ok((*one).clone()),
        [] => {
            let there = if all.is_empty() {
                "none".to_string()
            } else {
                all.iter()
                    .map(DeviceInfo::describe)
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            Err(IioError::missing(
                sysfs,
                format!(
                    "no IIO device `{spec}` (matched against iio:deviceN, name, label and \
                     of_node/compatible; there: {there})"
                ),
            ))
        }
        many => Err(IioError::new(
            sysfs,
            format!(
                "`{spec}` names {} devices ({}): pass iio:deviceN or a label",
                many.len(),
                many.iter()
                    .map(|d| d.describe())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

/// What a channel measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    Accel,
    AnglVel,
    Magn,
    Timestamp,
    Other,
}

impl Kind {
    /// The IIO channel type's name (`in_<type>_…`).
    pub fn iio_name(self) -> &'static str {
        match self {
            Kind::Accel => "accel",
            Kind::AnglVel => "anglvel",
            Kind::Magn => "magn",
            Kind::Timestamp => "timestamp",
            Kind::Other => "?",
        }
    }

    /// Into margbus's units from IIO's (m/s², rad/s, gauss → µT).
    pub fn to_margbus(self) -> f64 {
        match self {
            Kind::Magn => 100.0,
            _ => 1.0,
        }
    }
}

/// A scan element: `in_accel_x` with its `_index`, `_type` and `_en`.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// `in_accel_x`
    pub name: String,
    pub kind: Kind,
    /// 0, 1, 2 for x, y, z.
    pub axis: Option<usize>,
    pub index: u32,
    pub ty: ScanType,
    pub enabled: bool,
}

fn classify(name: &str) -> (Kind, Option<usize>) {
    let Some(rest) = name.strip_prefix("in_") else {
        return (Kind::Other, None);
    };
    let (ty, axis) = match rest.rsplit_once('_') {
        Some((t, "x")) => (t, Some(0)),
        Some((t, "y")) => (t, Some(1)),
        Some((t, "z")) => (t, Some(2)),
        _ => (rest, None),
    };
    let kind = match ty {
        "accel" => Kind::Accel,
        "anglvel" => Kind::AnglVel,
        "magn" => Kind::Magn,
        "timestamp" => Kind::Timestamp,
        _ => Kind::Other,
    };
    (kind, axis)
}

/// Where the scan elements and the buffer's attributes live: `scan_elements/` and `buffer/`,
/// or (kernels since 5.11 without the legacy names) `buffer0/` for both.
pub fn buffer_dirs(dev: &DeviceInfo) -> Result<(PathBuf, PathBuf), IioError> {
    let legacy = dev.dir.join("scan_elements");
    if legacy.is_dir() {
        return Ok((legacy, dev.dir.join("buffer")));
    }
    let b0 = dev.dir.join("buffer0");
    if b0.is_dir() {
        return Ok((b0.clone(), b0));
    }
    Err(IioError::new(
        &dev.dir,
        format!(
            "{} has no buffered interface (neither scan_elements/ nor buffer0/)",
            dev.name
        ),
    ))
}

/// Every scan element of a device. A `_type` that does not parse is an error naming its file.
pub fn channels(scan_dir: &Path) -> Result<Vec<Channel>, IioError> {
    let mut out = Vec::new();
    for f in names(scan_dir, "cannot list")? {
        let Some(name) = f.strip_suffix("_type") else {
            continue;
        };
        let tpath = scan_dir.join(&f);
        let ty: ScanType = read_attr(&tpath)?
            .unwrap_or_default()
            .parse()
            .map_err(|m: String| IioError::new(&tpath, m))?;
        let ipath = scan_dir.join(format!("{name}_index"));
        let index = read_attr(&ipath)?
            .ok_or_else(|| IioError::new(&ipath, "missing (every scan element has an index)"))?
            .parse::<u32>()
            .map_err(|_| IioError::new(&ipath, "not a number"))?;
        let epath = scan_dir.join(format!("{name}_en"));
        let enabled = read_attr(&epath)?.as_deref() == Some("1");
        let (kind, axis) = classify(name);
        out.push(Channel {
            name: name.to_string(),
            kind,
            axis,
            index,
            ty,
            enabled,
        });
    }
    out.sort_by_key(|c| c.index);
    Ok(out)
}

/// A number attribute: `in_accel_x_scale`, else `in_accel_scale` (shared by type); `None`
/// when neither exists.
fn channel_number(dev: &Path, ch: &Channel, what: &str) -> Result<Option<f64>, IioError> {
    let shared = format!("in_{}_{what}", ch.kind.iio_name());
    for f in [format!("{}_{what}", ch.name), shared] {
        let p = dev.join(&f);
        if let Some(v) = read_attr(&p)? {
            return v
                .parse::<f64>()
                .map(Some)
                .map_err(|_| IioError::new(&p, format!("`{v}` is not a number")));
        }
    }
    Ok(None)
}

/// A 3×3 matrix as the kernel prints a mount matrix: `a, b, c; d, e, f; g, h, i`.
pub type Matrix = [[f64; 3]; 3];

/// The identity.
pub const IDENTITY: Matrix = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Parses a mount matrix.
pub fn parse_matrix(text: &str) -> Option<Matrix> {
    let rows: Vec<&str> = text.trim().split(';').collect();
    if rows.len() != 3 {
        return None;
    }
    let mut m = [[0.0; 3]; 3];
    for (i, r) in rows.iter().enumerate() {
        let v: Vec<f64> = r
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .ok()?;
        if v.len() != 3 {
            return None;
        }
        m[i] = [v[0], v[1], v[2]];
    }
    Some(m)
}

/// The mount matrix that applies to channels of `kind`: `in_<type>_mount_matrix`,
/// `in_mount_matrix` (shared by direction) or `mount_matrix` (shared by all); the identity
/// when the driver has none.
pub fn mount_matrix(dev: &Path, kind: Kind) -> Result<(Matrix, Option<PathBuf>), IioError> {
    for f in [
        format!("in_{}_mount_matrix", kind.iio_name()),
        "in_mount_matrix".to_string(),
        "mount_matrix".to_string(),
    ] {
        let p = dev.join(&f);
        if let Some(v) = read_attr(&p)? {
            let m = parse_matrix(&v).ok_or_else(|| {
                IioError::new(
                    &p,
                    format!("`{v}` is not a 3×3 matrix `a, b, c; d, e, f; g, h, i`"),
                )
            })?;
            return Ok((m, Some(p)));
        }
    }
    Ok((IDENTITY, None))
}

/// `m · v`.
pub fn apply(m: &Matrix, v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// The sampling-frequency attribute for a device serving `kinds`: `sampling_frequency`
/// (shared by all), else `in_<type>_sampling_frequency` of the first kind.
pub fn sampling_frequency_file(dev: &Path, kinds: &[Kind]) -> Option<PathBuf> {
    let all = dev.join("sampling_frequency");
    if all.exists() {
        return Some(all);
    }
    kinds
        .iter()
        .map(|k| dev.join(format!("in_{}_sampling_frequency", k.iio_name())))
        .find(|p| p.exists())
}

/// How to set a device up for capture.
#[derive(Clone, Debug, Default)]
pub struct Setup {
    /// The sensor vectors this device provides.
    pub kinds: Vec<Kind>,
    /// Write `sampling_frequency`.
    pub rate_hz: Option<f64>,
    /// Write `trigger/current_trigger`.
    pub trigger: Option<String>,
    /// `buffer/length`, scans.
    pub buffer_length: u32,
    /// `buffer/watermark`, scans (1: wake on every scan).
    pub watermark: u32,
}

/// One used channel of a scan: where it is, how it decodes, what it becomes.
#[derive(Clone, Debug)]
pub struct Field {
    pub kind: Kind,
    pub axis: usize,
    pub offset: usize,
    pub ty: ScanType,
    /// `(raw + offset) × scale × unit` gives margbus's units in the sensor's own axes.
    pub raw_offset: f64,
    pub scale: f64,
}

/// A device set up and streaming: its character device open, and what it changed in sysfs,
/// put back (buffer disabled first) when dropped.
pub struct Capture {
    pub info: DeviceInfo,
    pub chardev: PathBuf,
    pub file: File,
    pub fields: Vec<Field>,
    /// Offset of the timestamp channel, when the device has one.
    pub timestamp: Option<(usize, ScanType)>,
    pub scan_bytes: usize,
    /// Mount matrix per kind (identity where the driver has none).
    pub mount: Vec<(Kind, Matrix)>,
    /// The rate the device reported after set-up, Hz.
    pub rate_hz: Option<f64>,
    /// `current_timestamp_clock` was set to monotonic (false: the device has no such file,
    /// its timestamps are in the kernel's default clock, CLOCK_REALTIME).
    pub monotonic: bool,
    undo: Vec<(PathBuf, String)>,
    enable: PathBuf,
}

impl Capture {
    /// Finds `spec` under `sysfs`, sets its buffer up and opens `dev/iio:deviceN`.
    pub fn open(sysfs: &Path, dev: &Path, spec: &str, setup: &Setup) -> Result<Capture, IioError> {
        let info = find(sysfs, spec)?;
        let (scan_dir, buf_dir) = buffer_dirs(&info)?;
        let enable = buf_dir.join("enable");
        match read_attr(&enable)?.as_deref() {
            Some("0") => {}
            Some("1") => {
                return Err(IioError::new(
                    &enable,
                    format!(
                        "{} is busy: its buffer is already enabled (another reader, or a \
                         process that died without disabling it: write 0 here)",
                        info.describe()
                    ),
                ))
            }
            Some(v) => return Err(IioError::new(&enable, format!("unexpected value `{v}`"))),
            None => return Err(IioError::missing(&enable, "missing: no buffer to enable")),
        }
        let all = channels(&scan_dir)?;
        // the channels this capture uses, x/y/z of each kind asked for, and the timestamp
        let mut used: Vec<&Channel> = Vec::new();
        for &k in &setup.kinds {
            for axis in 0..3 {
                let c = all
                    .iter()
                    .find(|c| c.kind == k && c.axis == Some(axis))
                    .ok_or_else(|| {
                        IioError::new(
                            scan_dir.join(format!(
                                "in_{}_{}_type",
                                k.iio_name(),
                                ["x", "y", "z"][axis]
                            )),
                            format!(
                                "{} has no {} {} channel (its scan elements: {})",
                                info.describe(),
                                k.iio_name(),
                                ["x", "y", "z"][axis],
                                all.iter()
                                    .map(|c| c.name.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        )
                    })?;
                used.push(c);
            }
        }
        let ts = all.iter().find(|c| c.kind == Kind::Timestamp);
        if let Some(t) = ts {
            used.push(t);
        }
        let mut cap = Capture {
            chardev: dev.join(&info.id),
            file: File::open("/dev/null").map_err(|e| IioError::new("/dev/null", e.to_string()))?,
            fields: Vec::new(),
            timestamp: None,
            scan_bytes: 0,
            mount: Vec::new(),
            rate_hz: None,
            monotonic: false,
            undo: Vec::new(),
            enable: enable.clone(),
            info,
        };
        // scale, offset and mount matrix before anything is changed: a bad file stops here
        let layout = Layout::new(&used.iter().map(|c| (c.index, c.ty)).collect::<Vec<_>>());
        for (c, &off) in used.iter().zip(&layout.offsets) {
            if c.kind == Kind::Timestamp {
                cap.timestamp = Some((off, c.ty));
                continue;
            }
            let d = &cap.info.dir;
            let scale = channel_number(d, c, "scale")?.unwrap_or(1.0);
            let raw_offset = channel_number(d, c, "offset")?.unwrap_or(0.0);
            cap.fields.push(Field {
                kind: c.kind,
                axis: c.axis.unwrap_or(0),
                offset: off,
                ty: c.ty,
                raw_offset,
                scale,
            });
        }
        for &k in &setup.kinds {
            cap.mount.push((k, mount_matrix(&cap.info.dir, k)?.0));
        }
        cap.scan_bytes = layout.scan_bytes;
        // the set-up, each change recorded for the undo
        let dir = cap.info.dir.clone();
        if let Some(t) = &setup.trigger {
            let p = dir.join("trigger/current_trigger");
            cap.set(&p, t)?;
        }
        if let Some(hz) = setup.rate_hz {
            match sampling_frequency_file(&dir, &setup.kinds) {
                Some(p) => {
                    cap.set(&p, &format!("{hz}"))?;
                    cap.rate_hz = read_attr(&p)?.and_then(|v| v.parse().ok());
                }
                None => {
                    eprintln!(
                        "margbus-ingest: {} has no sampling_frequency: --rate-hz {hz} not applied",
                        cap.info.describe()
                    );
                }
            }
        } else if let Some(p) = sampling_frequency_file(&dir, &setup.kinds) {
            // only for the summary: a driver may refuse the read (the bmi160 answers EINVAL
            // while its rate register holds a value outside its table)
            cap.rate_hz = match read_attr(&p) {
                Ok(v) => v.and_then(|v| v.parse().ok()),
                Err(e) => {
                    eprintln!("margbus-ingest: {e} (the rate is left out of the summary)");
                    None
                }
            };
        }
        // a trigger with a rate of its own (hrtimer, sysfs) paces the scans, whatever the
        // device's `sampling_frequency` says (the real bmi160 on an hrtimer at 200 Hz still
        // reports its own 100 Hz)
        if let Some(t) = &setup.trigger {
            if let Some(td) = find_trigger(sysfs, t)? {
                if let Some(hz) = read_attr(&td.join("sampling_frequency"))?
                    .and_then(|v| v.parse::<f64>().ok())
                    .filter(|hz| *hz > 0.0)
                {
                    cap.rate_hz = Some(hz);
                }
            }
        }
        let clock = dir.join("current_timestamp_clock");
        if clock.exists() {
            cap.set(&clock, "monotonic")?;
            cap.monotonic = true;
        }
        for c in &all {
            let want = used.iter().any(|u| u.name == c.name);
            if want != c.enabled {
                let p = scan_dir.join(format!("{}_en", c.name));
                cap.set(&p, if want { "1" } else { "0" })?;
            }
        }
        let length = buf_dir.join("length");
        if length.exists() {
            cap.set(&length, &setup.buffer_length.to_string())?;
        }
        let wm = buf_dir.join("watermark");
        if wm.exists() {
            cap.set(&wm, &setup.watermark.to_string())?;
        }
        cap.file = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
            .open(&cap.chardev)
            .map_err(|e| {
                let busy = e.raw_os_error() == Some(libc::EBUSY);
                let m = if busy {
                    format!(
                        "{} is busy: another process has it open ({e})",
                        cap.info.describe()
                    )
                } else {
                    format!("cannot open {}'s buffer: {e}", cap.info.describe())
                };
                if e.kind() == std::io::ErrorKind::NotFound {
                    IioError::missing(&cap.chardev, m)
                } else {
                    IioError::new(&cap.chardev, m)
                }
            })?;
        Ok(cap)
    }

    /// Enables the buffer: the scans start. Apart from [`Capture::open`] so that nothing is
    /// captured before anyone listens (an ingest that waits seconds for its subscribers would
    /// otherwise start with a full buffer of stale scans and a gap where the kernel dropped
    /// the rest: seen on the real bmi160).
    pub fn start(&mut self) -> Result<(), IioError> {
        write_attr(&self.enable, "1")?;
        self.undo.push((self.enable.clone(), "0".into()));
        Ok(())
    }

    /// Writes `value`, remembering the old one for the undo (only when it differs).
    fn set(&mut self, p: &Path, value: &str) -> Result<(), IioError> {
        let old = read_attr(p)?;
        if old.as_deref() == Some(value) {
            return Ok(());
        }
        write_attr(p, value)?;
        if let Some(o) = old {
            // a trigger's name, a clock, a number; `[monotonic]`-style lists are not values
            self.undo.push((p.to_path_buf(), o));
        }
        Ok(())
    }

    /// Decodes one scan into (timestamp ns, the vectors by kind in the sensor's axes after the
    /// mount matrix, margbus units).
    pub fn decode(&self, scan: &[u8], out: &mut Decoded) {
        out.t_ns = self
            .timestamp
            .map(|(off, ty)| ty.decode(&scan[off..off + ty.bytes()]));
        let mut raw: [[f64; 3]; 3] = [[f64::NAN; 3]; 3];
        for f in &self.fields {
            let v = f.ty.decode(&scan[f.offset..f.offset + f.ty.bytes()]) as f64;
            raw[slot(f.kind)][f.axis] = (v + f.raw_offset) * f.scale * f.kind.to_margbus();
        }
        for (k, m) in &self.mount {
            out.set(*k, apply(m, raw[slot(*k)]));
        }
    }
}

fn slot(k: Kind) -> usize {
    match k {
        Kind::Accel => 0,
        Kind::AnglVel => 1,
        _ => 2,
    }
}

/// One decoded scan.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Decoded {
    pub t_ns: Option<i64>,
    pub accel: Option<[f64; 3]>,
    pub gyro: Option<[f64; 3]>,
    pub magn: Option<[f64; 3]>,
}

impl Decoded {
    fn set(&mut self, k: Kind, v: [f64; 3]) {
        match k {
            Kind::Accel => self.accel = Some(v),
            Kind::AnglVel => self.gyro = Some(v),
            Kind::Magn => self.magn = Some(v),
            _ => {}
        }
    }
}

impl Drop for Capture {
    /// The buffer is disabled first, then every value is put back, last change first. A
    /// device that went away takes its files with it: those writes fail quietly.
    fn drop(&mut self) {
        if let Some(i) = self.undo.iter().position(|(p, _)| p == &self.enable) {
            let (p, v) = self.undo.remove(i);
            let _ = write_attr(&p, &v);
        }
        while let Some((p, v)) = self.undo.pop() {
            let _ = write_attr(&p, &v);
        }
    }
}

/// An `hrtimer` trigger created through configfs (`Documentation/iio/iio_configfs.rst`),
/// removed when dropped.
pub struct HrTimer {
    pub name: String,
    dir: PathBuf,
    /// Made by this process (removed on drop); false when it was there already (made at boot
    /// by root, for a service user that may not write configfs).
    created: bool,
}

impl HrTimer {
    /// `mkdir <configfs>/iio/triggers/hrtimer/NAME`, then sets the trigger's
    /// `sampling_frequency` once the kernel has made it (`triggerN` with that name).
    pub fn create(configfs: &Path, sysfs: &Path, name: &str, hz: f64) -> Result<HrTimer, IioError> {
        let parent = configfs.join("iio/triggers/hrtimer");
        if !parent.is_dir() {
            return Err(IioError::new(
                &parent,
                "missing: configfs not mounted or the iio-trig-hrtimer module not loaded \
                 (mount -t configfs none /sys/kernel/config; modprobe iio-trig-hrtimer)",
            ));
        }
        let dir = parent.join(name);
        let created = match fs::create_dir(&dir) {
            Ok(()) => true,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => false,
            Err(e) => {
                return Err(IioError::new(
                    &dir,
                    format!("cannot create the trigger: {e}"),
                ))
            }
        };
        let t = HrTimer {
            name: name.to_string(),
            dir,
            created,
        };
        let t0 = std::time::Instant::now();
        loop {
            if let Some(p) = find_trigger(sysfs, name)? {
                write_attr(&p.join("sampling_frequency"), &format!("{hz}"))?;
                return Ok(t);
            }
            if t0.elapsed() > std::time::Duration::from_secs(2) {
                return Err(IioError::new(
                    sysfs,
                    format!("the hrtimer trigger `{name}` did not appear as a triggerN device within 2 s"),
                ));
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
}

impl Drop for HrTimer {
    fn drop(&mut self) {
        if self.created {
            let _ = fs::remove_dir(&self.dir);
        }
    }
}

/// The `triggerN` directory whose `name` is `name`.
pub fn find_trigger(sysfs: &Path, name: &str) -> Result<Option<PathBuf>, IioError> {
    let Ok(entries) = names(sysfs, "") else {
        return Ok(None);
    };
    for f in entries.filter(|f| f.starts_with("trigger")) {
        let dir = sysfs.join(f);
        if read_attr(&dir.join("name"))?.as_deref() == Some(name) {
            return Ok(Some(dir));
        }
    }
    Ok(None)
}

/// The names in directory `dir`; a directory that cannot be listed is a missing-file error
/// saying `what`.
fn names(dir: &Path, what: &str) -> Result<impl Iterator<Item = String>, IioError> {
    let rd = fs::read_dir(dir).map_err(|e| IioError::missing(dir, format!("{what}: {e}")))?;
    Ok(rd
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_names_classify_by_type_and_axis() {
        assert_eq!(classify("in_accel_x"), (Kind::Accel, Some(0)));
        assert_eq!(classify("in_anglvel_z"), (Kind::AnglVel, Some(2)));
        assert_eq!(classify("in_magn_y"), (Kind::Magn, Some(1)));
        assert_eq!(classify("in_timestamp"), (Kind::Timestamp, None));
        assert_eq!(classify("in_temp"), (Kind::Other, None));
    }

    #[test]
    fn a_mount_matrix_parses_as_the_kernel_prints_it() {
        let m = parse_matrix("0, 1, 0; -1, 0, 0; 0, 0, 1").unwrap();
        assert_eq!(apply(&m, [1.0, 2.0, 3.0]), [2.0, -1.0, 3.0]);
        assert!(parse_matrix("1, 0, 0; 0, 1, 0").is_none());
        assert!(parse_matrix("1, 0; 0, 1, 0; 0, 0, 1").is_none());
    }
}
