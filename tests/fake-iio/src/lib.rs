//! Fake IIO trees for tests and benchmarks: the sysfs files that real drivers expose, and a
//! FIFO standing in for each `/dev/iio:deviceN` that a writer feeds with scans.
//!
//! Each family copies what its driver registers (channel names, `_index` order, `_type`
//! strings, scale attributes and their sharing, the mount-matrix attribute's name, the
//! trigger), read from the kernel sources named beside it. Values that depend on the chip's
//! configuration (full scale, rate) are the ones named in the comments.
//!
//! The writer lays scans out from the `_en` files as the kernel does after the ingest set the
//! device up ([`Layout`], the ingest's own); raw values are written with each channel's type.
//! Test support, not the product: the tests and `bench/` depend on it, no process does.

use margbus_publisher::iio::device::{apply, Kind, Matrix};
use margbus_publisher::iio::scan::{Layout, ScanType};
use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The driver families with a fixture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// InvenSense ICM-42688 (`drivers/iio/imu/inv_icm42600/`): accelerometer and gyro as two
    /// devices, big-endian words; with an AK09916 magnetometer (`drivers/iio/magnetometer/
    /// ak8975.c`) that has no trigger of its own (an hrtimer trigger drives it).
    Icm42688,
    /// InvenSense MPU-9250 (`drivers/iio/imu/inv_mpu6050/`): accelerometer, gyro and the
    /// AK8963 inside as one device, one scan.
    Mpu9250,
    /// ST LSM6DSO (`drivers/iio/imu/st_lsm6dsx/`): accelerometer and gyro as two devices,
    /// little-endian; with an LIS3MDL magnetometer (`drivers/iio/magnetometer/st_magn_core.c`).
    Lsm6dsoLis3mdl,
    /// Bosch BMI160 (`drivers/iio/imu/bmi160/`): accelerometer and gyro as one device, no
    /// trigger without its interrupt; with an AK8975 (`ak8975.c`). Copied from the real
    /// drivers' sysfs in the guest of `tests/kernel/` (Debian's 6.1, on i2c-stub), both on
    /// hrtimer triggers.
    Bmi160Ak8975,
}

impl Family {
    pub const ALL: [Family; 4] = [
        Family::Icm42688,
        Family::Mpu9250,
        Family::Lsm6dsoLis3mdl,
        Family::Bmi160Ak8975,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Family::Icm42688 => "icm42688",
            Family::Mpu9250 => "mpu9250",
            Family::Lsm6dsoLis3mdl => "lsm6dso+lis3mdl",
            Family::Bmi160Ak8975 => "bmi160+ak8975",
        }
    }
}

/// One fake device.
#[derive(Clone, Debug)]
pub struct FakeDevice {
    /// `iio:deviceN`
    pub id: String,
    pub name: String,
    /// What it measures (its `in_<type>` vectors).
    pub kinds: Vec<Kind>,
    /// `(channel, _index, _type)`, every scan element the driver registers.
    pub channels: Vec<(String, u32, String)>,
    /// The scale per kind (`in_<type>_scale` or per axis), IIO units per LSB.
    pub scale: Vec<(Kind, f64)>,
    /// The mount matrix the fixture writes.
    pub mount: Matrix,
    /// Other attributes, `(relative path, value)`.
    pub attrs: Vec<(String, String)>,
}

impl FakeDevice {
    /// Device `id` named `name` that measures the kinds of `scale` (with those scales).
    fn new(
        id: &str,
        name: &str,
        scale: &[(Kind, f64)],
        channels: Vec<(String, u32, String)>,
        mount: Matrix,
        attrs: Vec<(String, String)>,
    ) -> FakeDevice {
        FakeDevice {
            id: id.into(),
            name: name.into(),
            kinds: scale.iter().map(|s| s.0).collect(),
            channels,
            scale: scale.to_vec(),
            mount,
            attrs,
        }
    }

    fn scale_of(&self, k: Kind) -> f64 {
        self.scale.iter().find(|s| s.0 == k).map_or(1.0, |s| s.1)
    }
}

/// A fake tree: `<root>/sys` (the devices) and `<root>/dev` (their FIFOs), `<root>/config`.
pub struct FakeTree {
    pub root: PathBuf,
    pub family: Family,
    pub devices: Vec<FakeDevice>,
}

fn axes(prefix: &str, first: u32, ty: &str) -> Vec<(String, u32, String)> {
    ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(i, a)| (format!("in_{prefix}_{a}"), first + i as u32, ty.to_string()))
        .collect()
}

fn ch(name: &str, idx: u32, ty: &str) -> (String, u32, String) {
    (name.to_string(), idx, ty.to_string())
}

fn attr(p: &str, v: &str) -> (String, String) {
    (p.to_string(), v.to_string())
}

/// A rotation by 90° about z (x → y): a chip turned on its board, so the mount matrix is used.
const TURNED: Matrix = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
/// Upside down about x.
const FLIPPED: Matrix = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
const IDENT: Matrix = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// The attributes of a split driver's accelerometer or gyro (`in_<t>_scale` shared by type,
/// `sampling_frequency` and `mount_matrix` shared by all) and its device-tree compatible.
fn split_imu_attrs(
    t: &str,
    scale: f64,
    rates: [&str; 2],
    mount: &Matrix,
    compatible: &str,
) -> Vec<(String, String)> {
    vec![
        attr(&format!("in_{t}_scale"), &format!("{scale:.9}")),
        attr("sampling_frequency", rates[0]),
        attr("sampling_frequency_available", rates[1]),
        attr("mount_matrix", &matrix_text(mount)),
        attr("of_node/compatible", &format!("{compatible}\0")),
    ]
}

fn matrix_text(m: &Matrix) -> String {
    m.iter()
        .map(|r| {
            r.iter()
                .map(|v| format!("{}", *v as i32))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect::<Vec<_>>()
        .join("; ")
}

impl Family {
    /// The devices as the drivers register them.
    pub fn devices(self) -> Vec<FakeDevice> {
        let ts = "le:s64/64>>0"; // IIO_CHAN_SOFT_TIMESTAMP: s64, CPU (little) endian
        match self {
            Family::Icm42688 => {
                // inv_icm42600_accel.c / _gyro.c: INV_ICM42600_{ACCEL,GYRO}_CHAN, scan_type
                // s16/16 IIO_BE, scale shared by type (IIO_VAL_INT_PLUS_NANO: ±16 g 0.004788403
                // m/s², ±2000 dps 0.001065264 rad/s), sampling_frequency shared by all
                // (IIO_VAL_INT_PLUS_MICRO), IIO_MOUNT_MATRIX(IIO_SHARED_BY_ALL) → mount_matrix;
                // inv_icm42600_temp.h: the temperature at index 3; the timestamp at index 4.
                let rates = [
                    "1000.000000",
                    "12.500000 25.000000 50.000000 100.000000 200.000000 1000.000000 2000.000000 4000.000000",
                ];
                let imu = |n: &str, id: &str, k: Kind, scale: f64| {
                    let t = k.iio_name();
                    let mut c = axes(t, 0, "be:s16/16>>0");
                    c.push(ch("in_temp", 3, "le:s16/16>>0"));
                    c.push(ch("in_timestamp", 4, ts));
                    let attrs = split_imu_attrs(t, scale, rates, &TURNED, "invensense,icm42688");
                    FakeDevice::new(id, n, &[(k, scale)], c, TURNED, attrs)
                };
                // ak8975.c (AK09916): AK8975_CHANNEL s16/16 IIO_LE, raw separate, scale
                // shared by type (IIO_SHARED_BY_TYPE; the AK09916's 0.15 µT = 0.0015 G per
                // LSB), IIO_MOUNT_MATRIX(IIO_SHARED_BY_DIR) → in_mount_matrix, timestamp at
                // index 3; a triggered buffer with no trigger of its own.
                let mut magn_ch = axes("magn", 0, "le:s16/16>>0");
                magn_ch.push(ch("in_timestamp", 3, ts));
                vec![
                    imu("icm42688-accel", "iio:device0", Kind::Accel, 0.004788403),
                    imu("icm42688-gyro", "iio:device1", Kind::AnglVel, 0.001065264),
                    FakeDevice::new(
                        "iio:device2",
                        "ak09916",
                        &[(Kind::Magn, 0.0015)],
                        magn_ch,
                        FLIPPED,
                        vec![
                            attr("in_magn_scale", "0.001500"),
                            attr("in_mount_matrix", &matrix_text(&FLIPPED)),
                            attr("trigger/current_trigger", ""),
                            attr("of_node/compatible", "asahi-kasei,ak09916\0"),
                        ],
                    ),
                ]
            }
            Family::Mpu9250 => {
                // inv_mpu_iio.h enum inv_mpu6050_scan: accel 0–2, temp 3, gyro 4–6, magn
                // 7–9 (INV_MPU9X50_SCAN_MAGN_X = GYRO_Z + 1), timestamp 10;
                // inv_mpu_core.c INV_MPU6050_CHAN s16/16 IIO_BE, scale shared by type (±16 g
                // 0.004785 m/s², ±2000 dps 0.001064724 rad/s), IIO_MOUNT_MATRIX(
                // IIO_SHARED_BY_DIR) → in_mount_matrix; inv_mpu_magn.c: the magnetometer's
                // words in CPU order, 0.0015 G per LSB; the driver's own trigger
                // `<name>-dev<N>` is current from the probe.
                let mut c = axes("accel", 0, "be:s16/16>>0");
                c.push(ch("in_temp", 3, "be:s16/16>>0"));
                c.extend(axes("anglvel", 4, "be:s16/16>>0"));
                c.extend(axes("magn", 7, "le:s16/16>>0"));
                c.push(ch("in_timestamp", 10, ts));
                vec![FakeDevice::new(
                    "iio:device0",
                    "mpu9250",
                    &[
                        (Kind::Accel, 0.004785),
                        (Kind::AnglVel, 0.001064724),
                        (Kind::Magn, 0.0015),
                    ],
                    c,
                    IDENT,
                    vec![
                        attr("in_accel_scale", "0.004785"),
                        attr("in_anglvel_scale", "0.001064724"),
                        attr("in_magn_scale", "0.001500"),
                        attr("sampling_frequency", "50"),
                        attr("sampling_frequency_available", "10 20 50 100 200 500"),
                        attr("in_mount_matrix", &matrix_text(&IDENT)),
                        attr("trigger/current_trigger", "mpu9250-dev0"),
                        attr("label", "1-0068"),
                        attr("of_node/compatible", "invensense,mpu9250\0"),
                    ],
                )]
            }
            Family::Lsm6dsoLis3mdl => {
                // st_lsm6dsx.h ST_LSM6DSX_CHANNEL_ACC / _CHANNEL: s16/16 IIO_LE, scale shared
                // by type (±16 g IIO_G_TO_M_S_2(488000) = 0.004785645, ±2000 dps
                // IIO_DEGREE_TO_RAD(70000000) = 0.001221729), timestamp at index 3,
                // IIO_MOUNT_MATRIX(IIO_SHARED_BY_ALL) → mount_matrix; names
                // `<chip>_accel` / `<chip>_gyro`.
                let rates = [
                    "104.000000",
                    "12.500000 26.000000 52.000000 104.000000 208.000000 416.000000 833.000000 1666.000000",
                ];
                let imu = |n: &str, id: &str, k: Kind, scale: f64| {
                    let t = k.iio_name();
                    let mut c = axes(t, 0, "le:s16/16>>0");
                    c.push(ch("in_timestamp", 3, ts));
                    let attrs = split_imu_attrs(t, scale, rates, &IDENT, "st,lsm6dso");
                    FakeDevice::new(id, n, &[(k, scale)], c, IDENT, attrs)
                };
                // st_magn_core.c st_magn_2_16bit_channels (LIS3MDL): s16/16 IIO_LE, raw and
                // scale separate per axis (±4 G: 146 µG per LSB), timestamp at index 3,
                // IIO_MOUNT_MATRIX(IIO_SHARED_BY_ALL) → mount_matrix; the data-ready trigger
                // `<name>-trigger`.
                let mut mc = axes("magn", 0, "le:s16/16>>0");
                mc.push(ch("in_timestamp", 3, ts));
                vec![
                    imu("lsm6dso_accel", "iio:device0", Kind::Accel, 0.004785645),
                    imu("lsm6dso_gyro", "iio:device1", Kind::AnglVel, 0.001221729),
                    FakeDevice::new(
                        "iio:device2",
                        "lis3mdl",
                        &[(Kind::Magn, 0.000146)],
                        mc,
                        TURNED,
                        vec![
                            attr("in_magn_x_scale", "0.000146"),
                            attr("in_magn_y_scale", "0.000146"),
                            attr("in_magn_z_scale", "0.000146"),
                            attr("sampling_frequency", "80"),
                            attr("sampling_frequency_available", "1 2 3 5 10 20 40 80"),
                            attr("mount_matrix", &matrix_text(&TURNED)),
                            attr("trigger/current_trigger", "lis3mdl-trigger"),
                            attr("label", "magnetometer"),
                            attr("of_node/compatible", "st,lis3mdl-magn\0"),
                        ],
                    ),
                ]
            }
            Family::Bmi160Ak8975 => {
                // as the real drivers showed them (tests/kernel): bmi160_core.c's scan
                // indices leave 0–3 to an auxiliary magnetometer it does not register, so
                // gyro 4–6, accelerometer 7–9, timestamp 10; s16/16 IIO_LE; scales shared
                // by type (±8 g 0.002394 m/s², ±2000 °/s 0.001065 rad/s); rates per type;
                // in_mount_matrix. ak8975.c: per-axis scales (0.3 µT × the fuse ROM's
                // adjustment), timestamp at 3, no sampling_frequency.
                let mut c = axes("anglvel", 4, "le:s16/16>>0");
                c.extend(axes("accel", 7, "le:s16/16>>0"));
                c.push(ch("in_timestamp", 10, ts));
                let mut mc = axes("magn", 0, "le:s16/16>>0");
                mc.push(ch("in_timestamp", 3, ts));
                vec![
                    FakeDevice::new(
                        "iio:device0",
                        "bmi160",
                        &[(Kind::Accel, 0.002394), (Kind::AnglVel, 0.001065)],
                        c,
                        IDENT,
                        vec![
                            attr("in_accel_scale", "0.002394"),
                            attr("in_anglvel_scale", "0.001065"),
                            attr("in_accel_sampling_frequency", "100.000000"),
                            attr(
                                "in_accel_sampling_frequency_available",
                                "0.78125 1.5625 3.125 6.25 12.5 25 50 100 200 400 800 1600",
                            ),
                            attr("in_anglvel_sampling_frequency", "100.000000"),
                            attr(
                                "in_anglvel_sampling_frequency_available",
                                "25 50 100 200 400 800 1600 3200",
                            ),
                            attr("in_mount_matrix", &matrix_text(&IDENT)),
                            attr("trigger/current_trigger", ""),
                        ],
                    ),
                    FakeDevice::new(
                        "iio:device1",
                        "ak8975",
                        &[(Kind::Magn, 0.003)],
                        mc,
                        IDENT,
                        vec![
                            attr("in_magn_x_scale", "0.003000"),
                            attr("in_magn_y_scale", "0.003000"),
                            attr("in_magn_z_scale", "0.003000"),
                            attr("in_mount_matrix", &matrix_text(&IDENT)),
                            attr("trigger/current_trigger", ""),
                        ],
                    ),
                ]
            }
        }
    }
}

/// Creates a FIFO.
pub fn mkfifo(p: &Path) -> io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(p.as_os_str().as_bytes())?;
    // SAFETY: `c` is a valid NUL-terminated path.
    if unsafe { libc::mkfifo(c.as_ptr(), 0o600) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

impl FakeTree {
    /// Writes the family's tree under `root` (emptied first).
    pub fn build(root: &Path, family: Family) -> io::Result<FakeTree> {
        let _ = fs::remove_dir_all(root);
        let t = FakeTree {
            root: root.to_path_buf(),
            family,
            devices: family.devices(),
        };
        fs::create_dir_all(t.dev())?;
        fs::create_dir_all(t.configfs().join("iio/triggers/hrtimer"))?;
        for i in 0..t.devices.len() {
            t.add(i)?;
        }
        Ok(t)
    }

    pub fn sysfs(&self) -> PathBuf {
        self.root.join("sys")
    }
    pub fn dev(&self) -> PathBuf {
        self.root.join("dev")
    }
    pub fn configfs(&self) -> PathBuf {
        self.root.join("config")
    }
    pub fn dir(&self, i: usize) -> PathBuf {
        self.sysfs().join(&self.devices[i].id)
    }

    /// Writes device `i`'s files and its FIFO (as at probe time).
    pub fn add(&self, i: usize) -> io::Result<()> {
        let d = &self.devices[i];
        let dir = self.dir(i);
        let scan = dir.join("scan_elements");
        let buf = dir.join("buffer");
        fs::create_dir_all(&scan)?;
        fs::create_dir_all(&buf)?;
        fs::write(dir.join("name"), format!("{}\n", d.name))?;
        fs::write(dir.join("current_timestamp_clock"), "realtime\n")?;
        for (c, idx, ty) in &d.channels {
            fs::write(scan.join(format!("{c}_index")), format!("{idx}\n"))?;
            fs::write(scan.join(format!("{c}_type")), format!("{ty}\n"))?;
            fs::write(scan.join(format!("{c}_en")), "0\n")?;
        }
        for (p, v) in [("enable", "0"), ("length", "0"), ("watermark", "1")] {
            fs::write(buf.join(p), format!("{v}\n"))?;
        }
        for (p, v) in &d.attrs {
            let f = dir.join(p);
            fs::create_dir_all(f.parent().unwrap_or(&dir))?;
            if p.ends_with("compatible") {
                fs::write(f, v)?;
            } else {
                fs::write(f, format!("{v}\n"))?;
            }
        }
        let fifo = self.dev().join(&d.id);
        let _ = fs::remove_file(&fifo);
        mkfifo(&fifo)
    }

    /// Removes device `i` (its sysfs directory and its character device), as an unplug or
    /// a driver unbind does.
    pub fn remove(&self, i: usize) -> io::Result<()> {
        fs::remove_dir_all(self.dir(i))?;
        fs::remove_file(self.dev().join(&self.devices[i].id))
    }

    /// The hrtimer triggers the kernel creates for the configfs `mkdir`s of
    /// [`FakeTree::ingest_args`]: the fixture plays the kernel's part (`triggerN/name`,
    /// `triggerN/sampling_frequency`).
    pub fn add_triggers(&self) -> io::Result<()> {
        match self.family {
            Family::Icm42688 => self.add_trigger(0, "magn-100"),
            Family::Bmi160Ak8975 => {
                self.add_trigger(0, "imu-286")?;
                self.add_trigger(1, "magn-95")
            }
            _ => Ok(()),
        }
    }

    /// One hrtimer trigger as the kernel makes it: see [`FakeTree::add_triggers`].
    pub fn add_trigger(&self, n: u32, name: &str) -> io::Result<()> {
        let d = self.sysfs().join(format!("trigger{n}"));
        fs::create_dir_all(&d)?;
        fs::write(d.join("name"), format!("{name}\n"))?;
        fs::write(d.join("sampling_frequency"), "100\n")
    }

    /// The `margbus ingest iio` arguments for this tree (`--magn` where the family has one).
    pub fn ingest_args(&self) -> Vec<String> {
        let name = |k: Kind| {
            self.devices
                .iter()
                .find(|d| d.kinds.contains(&k))
                .map(|d| d.name.clone())
                .unwrap_or_default()
        };
        let mut a = vec![
            "iio".to_string(),
            "--sysfs".into(),
            self.sysfs().display().to_string(),
            "--dev".into(),
            self.dev().display().to_string(),
            "--configfs".into(),
            self.configfs().display().to_string(),
            "--accel".into(),
            name(Kind::Accel),
            "--gyro".into(),
            name(Kind::AnglVel),
            "--magn".into(),
            name(Kind::Magn),
        ];
        match self.family {
            Family::Icm42688 => {
                // the AK09916 has no trigger of its own
                a.extend(["--hrtimer".into(), "magn-100@100".into()]);
                a.extend(["--magn-trigger".into(), "magn-100".into()]);
            }
            Family::Bmi160Ak8975 => {
                // neither has a trigger of its own here (the BMI160's needs its interrupt)
                a.extend(["--hrtimer".into(), "imu-286@285.714286,magn-95@95".into()]);
                a.extend(["--accel-trigger".into(), "imu-286".into()]);
                a.extend(["--magn-trigger".into(), "magn-95".into()]);
            }
            _ => {}
        }
        a
    }

    /// The raw words that device `i` would report for a vector `v` in margbus units and the
    /// board's axes (after the mount matrix): the mount matrix undone (it is a rotation, so
    /// its transpose), divided by the scale, rounded.
    pub fn quantize(&self, i: usize, k: Kind, v: [f64; 3]) -> [i64; 3] {
        let d = &self.devices[i];
        let m = &d.mount;
        let mt = [
            [m[0][0], m[1][0], m[2][0]],
            [m[0][1], m[1][1], m[2][1]],
            [m[0][2], m[1][2], m[2][2]],
        ];
        let s = apply(&mt, v);
        let unit = d.scale_of(k) * k.to_margbus();
        s.map(|x| (x / unit).round() as i64)
    }

    /// What the ingest makes of raw words (in the board's axes, margbus units): the driver's
    /// formula, `raw × scale`, then the mount matrix.
    pub fn decoded(&self, i: usize, k: Kind, raw: [i64; 3]) -> [f64; 3] {
        let d = &self.devices[i];
        let s = d.scale_of(k);
        let unit = k.to_margbus();
        apply(&d.mount, raw.map(|r| (r as f64 + 0.0) * s * unit))
    }

    /// The index of the device that reports `k`.
    pub fn device_of(&self, k: Kind) -> usize {
        self.devices
            .iter()
            .position(|d| d.kinds.contains(&k))
            .unwrap_or(0)
    }
}

/// The writing end of every device's FIFO, with the scan layout the ingest enabled.
pub struct Writer {
    pub files: Vec<Option<File>>,
    layouts: Vec<Vec<(String, usize, ScanType)>>,
    scan_bytes: Vec<usize>,
}

impl Writer {
    /// Opens every FIFO for writing once the reader has it open, and reads the layout from
    /// the `_en` files (waits up to `timeout` for the ingest to set every device up).
    pub fn open(tree: &FakeTree, timeout: Duration) -> io::Result<Writer> {
        let mut w = Writer {
            files: Vec::new(),
            layouts: Vec::new(),
            scan_bytes: Vec::new(),
        };
        for i in 0..tree.devices.len() {
            let (f, l, n) = Self::open_one(tree, i, timeout)?;
            w.files.push(Some(f));
            w.layouts.push(l);
            w.scan_bytes.push(n);
        }
        Ok(w)
    }

    /// Opens device `i` again (after [`FakeTree::add`]).
    pub fn reopen(&mut self, tree: &FakeTree, i: usize, timeout: Duration) -> io::Result<()> {
        let (f, l, n) = Self::open_one(tree, i, timeout)?;
        self.files[i] = Some(f);
        self.layouts[i] = l;
        self.scan_bytes[i] = n;
        Ok(())
    }

    #[allow(clippy::type_complexity)]
    fn open_one(
        tree: &FakeTree,
        i: usize,
        timeout: Duration,
    ) -> io::Result<(File, Vec<(String, usize, ScanType)>, usize)> {
        let fifo = tree.dev().join(&tree.devices[i].id);
        let t0 = Instant::now();
        let enable = tree.dir(i).join("buffer/enable");
        let f = loop {
            // O_NONBLOCK open of a FIFO's write end fails (ENXIO) until a reader has it open
            let ready = fs::read_to_string(&enable).is_ok_and(|v| v.trim() == "1");
            if ready {
                match OpenOptions::new()
                    .write(true)
                    .custom_flags(libc::O_NONBLOCK)
                    .open(&fifo)
                {
                    Ok(f) => break f,
                    Err(e) if e.raw_os_error() == Some(libc::ENXIO) => {}
                    Err(e) => return Err(e),
                }
            }
            if t0.elapsed() > timeout {
                return Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    format!("{}: no reader set the device up", fifo.display()),
                ));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        // blocking writes from here on
        set_blocking(&f)?;
        let scan = tree.dir(i).join("scan_elements");
        let mut enabled = Vec::new();
        for (c, idx, ty) in &tree.devices[i].channels {
            let en = fs::read_to_string(scan.join(format!("{c}_en")))?;
            if en.trim() == "1" {
                let st: ScanType = ty
                    .parse()
                    .map_err(|e: String| io::Error::new(io::ErrorKind::InvalidData, e))?;
                enabled.push((c.clone(), *idx, st));
            }
        }
        let layout = Layout::new(&enabled.iter().map(|(_, i, t)| (*i, *t)).collect::<Vec<_>>());
        let l = enabled
            .into_iter()
            .zip(layout.offsets)
            .map(|((c, _, t), off)| (c, off, t))
            .collect();
        Ok((f, l, layout.scan_bytes))
    }

    /// One scan of device `i`: raw words per kind and the timestamp (ns).
    pub fn scan(&self, i: usize, raw: &[(Kind, [i64; 3])], t_ns: i64) -> Vec<u8> {
        let mut b = vec![0u8; self.scan_bytes[i]];
        for (c, off, ty) in &self.layouts[i] {
            let n = ty.bytes();
            if c == "in_timestamp" {
                ty.encode(t_ns, &mut b[*off..*off + n]);
                continue;
            }
            for (k, v) in raw {
                let pre = format!("in_{}_", k.iio_name());
                if let Some(a) = c.strip_prefix(&pre) {
                    let axis = match a {
                        "x" => 0,
                        "y" => 1,
                        _ => 2,
                    };
                    ty.encode(v[axis], &mut b[*off..*off + n]);
                }
            }
        }
        b
    }

    /// Writes bytes to device `i`'s FIFO.
    pub fn write(&mut self, i: usize, bytes: &[u8]) -> io::Result<()> {
        match &mut self.files[i] {
            Some(f) => f.write_all(bytes),
            None => Err(io::Error::new(io::ErrorKind::NotConnected, "closed")),
        }
    }
}

fn set_blocking(f: &File) -> io::Result<()> {
    use std::os::fd::AsRawFd;
    let fd = f.as_raw_fd();
    // SAFETY: fcntl on an fd we own.
    unsafe {
        let fl = libc::fcntl(fd, libc::F_GETFL);
        if fl < 0 || libc::fcntl(fd, libc::F_SETFL, fl & !libc::O_NONBLOCK) < 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}
