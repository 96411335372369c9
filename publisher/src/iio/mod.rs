//! `margbus ingest iio`: the IMU and magnetometer of a Linux flight computer, read through
//! the IIO buffered interface (`/sys/bus/iio/devices`, `/dev/iio:deviceN`) without libiio,
//! so that a fake tree (`--sysfs`, `--dev`; the `margbus-fake-iio` test crate makes one)
//! stands in for the hardware in tests.
//!
//! - **Devices:** `--accel`, `--gyro` and `--magn` each name a device by `iio:deviceN`,
//!   `name`, `label` or device-tree compatible; one device may serve several (MPU-6050:
//!   accel and gyro in one scan). Each is set up as the kernel documents
//!   ([`device::Capture::open`]) and put back as it was on exit, SIGTERM included.
//! - **Decoding:** every `_type` ([`scan::ScanType`]), `_index` order with natural
//!   alignment ([`scan::Layout`]), `(raw + offset) × scale` per channel, IIO's units to
//!   margbus's (gauss → µT), the driver's mount matrix, then the board-to-body rotation
//!   (`--board-to-body`, one of the 24 axis permutations). A read that ends inside a scan
//!   keeps the partial scan for the next read.
//! - **Time and pairing:** the gyro drives the stream: every gyro scan is published once,
//!   stamped with its IIO timestamp (CLOCK_MONOTONIC, `current_timestamp_clock`). Where the
//!   accelerometer is a separate device (ICM-42688, LSM6DSx), the gyro scan takes the
//!   accelerometer scan whose timestamp is within `--pair-tolerance-us` (default half a gyro
//!   period). Accelerometer scans older than that are dropped and counted; if the
//!   accelerometer skipped the scan (its next one is later), or none arrived within a period
//!   plus 1 ms, the sample goes out without the `ACCEL` bit rather than wait.
//! - **Magnetometer at its own rate:** a field reading goes into the first gyro sample whose
//!   timestamp is not earlier than the reading's by more than the tolerance, with the `MAG`
//!   bit; every other sample has no field. Two readings before one sample: the newer wins
//!   (counted).
//! - **Faults:** a device missing, busy, or with a malformed attribute stops the start with a
//!   message that names the file. A device that goes away mid-run stops the stream (the
//!   estimator's input deadline then reports stale input); with `--reopen` the ingest waits
//!   for it, sets it up again and goes on, the first sample marked `STREAM_START`.

pub mod device;
pub mod scan;

use crate::source::{Next, SampleSource};
use device::{Capture, Decoded, HrTimer, IioError, Kind, Setup};
use margbus_msg::{validity, MargSample};
use margbus_runtime::stats::Stage;
use margbus_runtime::{now_ns, summary, Error};
use std::collections::VecDeque;
use std::io::Read;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// A gyro silent this long has every device's presence checked, ns.
const GYRO_QUIET_NS: u64 = 50_000_000;

/// `margbus ingest iio …`
#[derive(clap::Args, Debug, Clone)]
pub struct IioArgs {
    /// The accelerometer's device: `iio:deviceN`, its name, label or compatible.
    #[arg(long, value_name = "DEV")]
    pub accel: String,
    /// The gyroscope's device (may be the accelerometer's).
    #[arg(long, value_name = "DEV")]
    pub gyro: String,
    /// The magnetometer's device, at its own rate (may be one of the above).
    #[arg(long, value_name = "DEV")]
    pub magn: Option<String>,
    /// The IIO devices' sysfs directory.
    #[arg(long, value_name = "DIR", default_value = "/sys/bus/iio/devices")]
    pub sysfs: PathBuf,
    /// Where the devices' character devices (`iio:deviceN`) are.
    #[arg(long, value_name = "DIR", default_value = "/dev")]
    pub dev: PathBuf,
    /// configfs, for `--hrtimer`.
    #[arg(long, value_name = "DIR", default_value = "/sys/kernel/config")]
    pub configfs: PathBuf,
    /// Write the accelerometer's and gyro's `sampling_frequency` (Hz); the rate the device
    /// reports back is printed and put in the summary.
    #[arg(long, value_name = "HZ")]
    pub rate_hz: Option<f64>,
    /// Write the magnetometer's `sampling_frequency` (Hz).
    #[arg(long, value_name = "HZ")]
    pub magn_rate_hz: Option<f64>,
    /// Set the accelerometer's `trigger/current_trigger` (drivers with a triggered buffer).
    #[arg(long, value_name = "NAME")]
    pub accel_trigger: Option<String>,
    /// Set the gyro's `trigger/current_trigger`.
    #[arg(long, value_name = "NAME")]
    pub gyro_trigger: Option<String>,
    /// Set the magnetometer's `trigger/current_trigger` (ak8975, bmc150_magn, st_magn
    /// without a data-ready interrupt: see docs/iio.md).
    #[arg(long, value_name = "NAME")]
    pub magn_trigger: Option<String>,
    /// Create an hrtimer trigger `NAME` ticking at `HZ` through configfs before the set-up,
    /// and remove it on exit (then pass `--magn-trigger NAME`).
    #[arg(long, value_name = "NAME@HZ", value_delimiter = ',')]
    pub hrtimer: Vec<String>,
    /// The body axes (FRD) in the board's axes after the mount matrix: `x,y,z` is the
    /// identity, `y,x,-z` a board whose x points right, y forward and z up.
    #[arg(long, value_name = "AXES", default_value = "x,y,z")]
    pub board_to_body: String,
    /// Pair accelerometer and gyro scans whose timestamps differ by at most this, µs
    /// (default: half the gyro's period).
    #[arg(long, value_name = "US")]
    pub pair_tolerance_us: Option<f64>,
    /// `buffer/length`, scans.
    #[arg(long, default_value_t = 256)]
    pub buffer_length: u32,
    /// `buffer/watermark`, scans: 1 wakes the ingest on every scan.
    #[arg(long, default_value_t = 1)]
    pub watermark: u32,
    /// A device that goes away mid-run is waited for and set up again (else the ingest ends
    /// with an error).
    #[arg(long)]
    pub reopen: bool,
}

/// The body-from-board rotation `--board-to-body` describes: a signed permutation with
/// determinant +1 (the 24 orientations).
pub fn parse_board_to_body(s: &str) -> Result<device::Matrix, margbus_runtime::Error> {
    let bad = |why: &str| {
        margbus_runtime::Error::value(
            "--board-to-body",
            format!("`{s}`"),
            format!("{why} (e.g. `x,y,z`, `y,x,-z`, `-x,-y,z`)"),
        )
    };
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(bad("three comma-separated axes"));
    }
    let mut m = [[0.0; 3]; 3];
    for (i, p) in parts.iter().enumerate() {
        let (sign, axis) = match p.strip_prefix('-') {
            Some(a) => (-1.0, a),
            None => (1.0, p.strip_prefix('+').unwrap_or(p)),
        };
        let j = match axis {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return Err(bad(&format!("`{p}` is not ±x, ±y or ±z"))),
        };
        m[i][j] = sign;
    }
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if det == 0.0 {
        return Err(bad("each board axis must be used once"));
    }
    if det < 0.0 {
        return Err(bad(
            "a mirror image, not a rotation: flip the sign of one axis",
        ));
    }
    Ok(m)
}

/// What the capture counted, for the summary.
pub use margbus_runtime::summary::IioCounts as Counts;

/// Why the IIO source did not open: a command-line value it refused, or a device, trigger
/// or attribute file (the error names it).
#[derive(Debug)]
pub enum OpenError {
    Arg(margbus_runtime::Error),
    Device(IioError),
}

impl std::fmt::Display for OpenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OpenError::Arg(e) => write!(f, "{e}"),
            OpenError::Device(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for OpenError {}

impl From<margbus_runtime::Error> for OpenError {
    fn from(e: margbus_runtime::Error) -> Self {
        OpenError::Arg(e)
    }
}

impl From<IioError> for OpenError {
    fn from(e: IioError) -> Self {
        OpenError::Device(e)
    }
}

impl From<OpenError> for String {
    fn from(e: OpenError) -> String {
        e.to_string()
    }
}

struct Dev {
    cap: Capture,
    buf: Vec<u8>,
    kinds: Vec<Kind>,
}

/// A gyro scan waiting for its accelerometer scan.
#[derive(Clone, Copy)]
struct Pending {
    scan: Decoded,
    t_ns: i64,
    arrived_ns: u64,
}

/// The capture: devices open, scans queued, samples made.
pub struct Iio {
    args: IioArgs,
    body: device::Matrix,
    devs: Vec<Dev>,
    _timers: Vec<HrTimer>,
    gyro_q: VecDeque<Pending>,
    accel_q: VecDeque<(i64, [f64; 3])>,
    magn_q: VecDeque<(i64, [f64; 3])>,
    accel_separate: bool,
    magn_separate: bool,
    period_ns: Option<u64>,
    last_gyro_t: Option<i64>,
    /// Since when no gyro scan has arrived (None: one came on the last wake),
    /// CLOCK_MONOTONIC ns; read only on wakes without one, off the hot path.
    gyro_quiet_since: Option<u64>,
    restart: bool,
    /// The stream ended: a device went away and, with `--reopen`, did not come back before
    /// the ingest was told to stop.
    stopped: bool,
    /// The IIO timestamp of the sample last handed out, ns.
    last_t_ns: i64,
    pub counts: Counts,
    /// IIO timestamp → publish, ns (the ingest's added latency when the timestamps are
    /// CLOCK_MONOTONIC).
    pub added_latency: Stage,
    /// The rates the devices reported, Hz.
    pub rates: Vec<(String, Option<f64>)>,
}

impl Iio {
    /// Creates the hrtimer triggers asked for and sets every device up; the source's
    /// `start` enables them.
    pub fn open(args: IioArgs) -> Result<Iio, OpenError> {
        let body = parse_board_to_body(&args.board_to_body)?;
        if let Some(t) = args.pair_tolerance_us {
            if !(t.is_finite() && t > 0.0) {
                return Err(
                    margbus_runtime::Error::value("--pair-tolerance-us", t, "must be > 0").into(),
                );
            }
        }
        let mut timers = Vec::new();
        for h in &args.hrtimer {
            let (name, hz) = h
                .split_once('@')
                .and_then(|(n, hz)| Some((n, hz.parse::<f64>().ok()?)))
                .filter(|(n, hz)| !n.is_empty() && *hz > 0.0)
                .ok_or_else(|| {
                    margbus_runtime::Error::value("--hrtimer", h, "NAME@HZ, e.g. magn-50@50")
                })?;
            timers.push(HrTimer::create(&args.configfs, &args.sysfs, name, hz)?);
        }
        let mut me = Iio {
            body,
            devs: Vec::new(),
            _timers: timers,
            gyro_q: VecDeque::new(),
            accel_q: VecDeque::new(),
            magn_q: VecDeque::new(),
            accel_separate: false,
            magn_separate: false,
            period_ns: None,
            last_gyro_t: None,
            gyro_quiet_since: None,
            restart: false,
            stopped: false,
            last_t_ns: 0,
            counts: Counts::default(),
            added_latency: Stage::new("iio timestamp -> publish"),
            rates: Vec::new(),
            args,
        };
        me.open_devices()?;
        Ok(me)
    }

    /// Enables every device's buffer.
    fn start_devices(&mut self) -> Result<(), IioError> {
        self.gyro_quiet_since = None;
        self.devs.iter_mut().try_for_each(|d| d.cap.start())
    }

    /// The devices by role, grouped where one device serves several.
    fn open_devices(&mut self) -> Result<(), IioError> {
        let a = &self.args;
        let roles: Vec<(&str, Kind, Option<f64>, Option<String>)> = [
            a.magn
                .as_deref()
                .map(|m| (m, Kind::Magn, a.magn_rate_hz, a.magn_trigger.clone())),
            Some((
                a.accel.as_str(),
                Kind::Accel,
                a.rate_hz,
                a.accel_trigger.clone(),
            )),
            Some((
                a.gyro.as_str(),
                Kind::AnglVel,
                a.rate_hz,
                a.gyro_trigger.clone(),
            )),
        ]
        .into_iter()
        .flatten()
        .collect();
        // group by the device each spec resolves to
        let mut groups: Vec<(device::DeviceInfo, Setup)> = Vec::new();
        for (spec, kind, rate, trig) in roles {
            let info = device::find(&a.sysfs, spec)?;
            match groups.iter_mut().find(|(i, _)| i.id == info.id) {
                Some((_, s)) => {
                    s.kinds.push(kind);
                    s.rate_hz = s.rate_hz.or(rate);
                    s.trigger = s.trigger.clone().or(trig);
                }
                None => groups.push((
                    info,
                    Setup {
                        kinds: vec![kind],
                        rate_hz: rate,
                        trigger: trig,
                        buffer_length: a.buffer_length,
                        watermark: a.watermark,
                    },
                )),
            }
        }
        self.devs.clear();
        self.rates.clear();
        for (info, setup) in groups {
            let cap = Capture::open(&a.sysfs, &a.dev, &info.id, &setup)?;
            if !cap.monotonic {
                eprintln!(
                    "margbus-ingest: {} has no current_timestamp_clock: its timestamps are the \
                     kernel's default clock",
                    cap.info.describe()
                );
            }
            if cap.timestamp.is_none() {
                eprintln!(
                    "margbus-ingest: {} has no timestamp channel: samples are stamped when read",
                    cap.info.describe()
                );
            }
            self.rates.push((cap.info.describe(), cap.rate_hz));
            self.devs.push(Dev {
                buf: Vec::with_capacity(cap.scan_bytes * 64),
                kinds: setup.kinds.clone(),
                cap,
            });
        }
        let gyro_dev = self
            .devs
            .iter()
            .position(|d| d.kinds.contains(&Kind::AnglVel));
        let with = |k| self.devs.iter().position(|d| d.kinds.contains(&k));
        self.accel_separate = with(Kind::Accel) != gyro_dev;
        self.magn_separate = self.args.magn.is_some() && with(Kind::Magn) != gyro_dev;
        if self.period_ns.is_none() {
            self.period_ns = gyro_dev
                .and_then(|g| self.devs[g].cap.rate_hz)
                .filter(|r| *r > 0.0)
                .map(|r| (1e9 / r).round() as u64);
        }
        Ok(())
    }

    /// What the devices are, for the start-up line.
    pub fn describe(&self) -> String {
        self.rates
            .iter()
            .map(|(d, r)| match r {
                Some(r) => format!("{d} at {r} Hz"),
                None => d.clone(),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    fn tolerance_ns(&self) -> i64 {
        match (self.args.pair_tolerance_us, self.period_ns) {
            (Some(us), _) => (us * 1e3) as i64,
            (None, Some(p)) => p as i64 / 2,
            (None, None) => 250_000,
        }
    }

    /// Waits up to `timeout_ms` for data and reads every device into the queues. `Err`
    /// when a device went away (with `missing` set) or failed.
    fn pump(&mut self, timeout_ms: i32) -> Result<(), IioError> {
        // at most three devices (accelerometer, gyro, magnetometer): on the stack, so a wake at
        // 2 kHz allocates nothing
        let mut all = [libc::pollfd {
            fd: -1,
            events: 0,
            revents: 0,
        }; 3];
        let gyro_before = self.counts.gyro_scans;
        let fds = &mut all[..self.devs.len()];
        for (p, d) in fds.iter_mut().zip(&self.devs) {
            (p.fd, p.events) = (d.cap.file.as_raw_fd(), libc::POLLIN);
        }
        // SAFETY: `fds` is a valid array of pollfd for the duration of the call.
        let n = unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, timeout_ms) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(IioError::new("poll", e.to_string()));
            }
        }
        for (i, pfd) in fds.iter().enumerate() {
            if pfd.revents & libc::POLLIN == 0
                && pfd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0
            {
                let d = &self.devs[i].cap;
                return Err(IioError {
                    missing: true,
                    ..IioError::new(
                        &d.chardev,
                        format!("{} went away (hang-up)", d.info.describe()),
                    )
                });
            }
        }
        if fds.iter().any(|p| p.revents & libc::POLLIN != 0) {
            // the gyro device first, whether poll saw it or not, then every other one: a
            // field or accelerometer scan that reached its buffer before the gyro scans
            // just read is then read too, so the pairing below never decides without it
            // (read the other way round, a reader that lags the devices, as under
            // emulation, gave a field to the sample after its own; so did a wake by the
            // magnetometer alone when it came before the gyro in the device order). A
            // gyro device that is gone answers the read with ENODEV (an unregistered
            // buffer answers poll with nothing, drivers/iio/industrialio-buffer.c).
            let first = self
                .devs
                .iter()
                .position(|d| d.kinds.contains(&Kind::AnglVel));
            if let Some(g) = first {
                self.read_dev(g)?;
            }
            for i in 0..self.devs.len() {
                if Some(i) != first {
                    self.read_dev(i)?;
                }
            }
        }
        let quiet = if self.counts.gyro_scans != gyro_before {
            self.gyro_quiet_since = None;
            false
        } else {
            let now = now_ns();
            let since = *self.gyro_quiet_since.get_or_insert(now);
            n == 0 || now - since > GYRO_QUIET_NS
        };
        if quiet {
            // quiet, or the gyro quiet while another device keeps waking the ingest: is
            // every device still there? (a removed device's chardev may just be silent)
            for d in &self.devs {
                if !d.cap.info.dir.exists() {
                    return Err(IioError {
                        missing: true,
                        ..IioError::new(
                            &d.cap.info.dir,
                            format!("{} went away", d.cap.info.describe()),
                        )
                    });
                }
            }
        }
        Ok(())
    }

    fn read_dev(&mut self, i: usize) -> Result<(), IioError> {
        let d = &mut self.devs[i];
        let sb = d.cap.scan_bytes;
        loop {
            let have = d.buf.len();
            d.buf.resize(have + sb * 64, 0);
            match d.cap.file.read(&mut d.buf[have..]) {
                Ok(0) => {
                    d.buf.truncate(have);
                    return Err(IioError {
                        missing: true,
                        ..IioError::new(
                            &d.cap.chardev,
                            format!("{} went away (end of file)", d.cap.info.describe()),
                        )
                    });
                }
                Ok(got) => {
                    d.buf.truncate(have + got);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    d.buf.truncate(have);
                    break;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {
                    d.buf.truncate(have);
                }
                Err(e) => {
                    d.buf.truncate(have);
                    let gone = matches!(e.raw_os_error(), Some(libc::ENODEV) | Some(libc::EIO));
                    return Err(IioError {
                        missing: gone,
                        ..IioError::new(&d.cap.chardev, format!("read: {e}"))
                    });
                }
            }
        }
        let whole = d.buf.len() / sb * sb;
        if whole != d.buf.len() {
            self.counts.partial_reads += 1;
        }
        let arrived = now_ns();
        let mut k = 0;
        while k < whole {
            let mut dec = Decoded::default();
            d.cap.decode(&d.buf[k..k + sb], &mut dec);
            k += sb;
            let t = dec.t_ns.unwrap_or(arrived as i64);
            if d.kinds.contains(&Kind::AnglVel) {
                self.counts.gyro_scans += 1;
                self.gyro_q.push_back(Pending {
                    scan: dec,
                    t_ns: t,
                    arrived_ns: arrived,
                });
            } else {
                if let (true, Some(a)) = (d.kinds.contains(&Kind::Accel), dec.accel) {
                    self.counts.accel_scans += 1;
                    self.accel_q.push_back((t, a));
                }
                if let (true, Some(m)) = (d.kinds.contains(&Kind::Magn), dec.magn) {
                    self.counts.magn_scans += 1;
                    self.magn_q.push_back((t, m));
                }
            }
        }
        d.buf.drain(..whole);
        Ok(())
    }

    /// The next sample that is ready, in gyro order, and its IIO timestamp; `None` while
    /// the queue is empty or its first gyro scan still waits for its accelerometer scan.
    fn pop_ready(&mut self) -> Option<(MargSample, i64)> {
        if let Some(&g) = self.gyro_q.front() {
            let tol = self.tolerance_ns();
            let accel = if !self.accel_separate {
                g.scan.accel
            } else {
                while self.accel_q.front().is_some_and(|a| a.0 < g.t_ns - tol) {
                    self.accel_q.pop_front();
                    self.counts.accel_unpaired += 1;
                }
                match self.accel_q.front() {
                    Some(&(t, a)) if t <= g.t_ns + tol => {
                        self.accel_q.pop_front();
                        Some(a)
                    }
                    Some(_) => {
                        self.counts.accel_missing += 1;
                        None
                    }
                    None => {
                        let wait = self.period_ns.unwrap_or(1_000_000) + 1_000_000;
                        if now_ns().saturating_sub(g.arrived_ns) < wait {
                            return None;
                        }
                        self.counts.accel_missing += 1;
                        None
                    }
                }
            };
            self.gyro_q.pop_front();
            let magn = if !self.magn_separate {
                if self.args.magn.is_some() {
                    g.scan.magn
                } else {
                    None
                }
            } else {
                let mut m = None;
                while let Some(&(t, v)) = self.magn_q.front() {
                    if t > g.t_ns + tol {
                        break;
                    }
                    if m.is_some() {
                        self.counts.magn_superseded += 1;
                    }
                    m = Some(v);
                    self.magn_q.pop_front();
                }
                m
            };
            if self.args.pair_tolerance_us.is_none() {
                if let Some(p) = self.last_gyro_t {
                    // the period from the stream when the device did not say
                    if self.period_ns.is_none() && g.t_ns > p {
                        self.period_ns = Some((g.t_ns - p) as u64);
                    }
                }
            }
            self.last_gyro_t = Some(g.t_ns);
            return Some((self.sample(&g, accel, magn), g.t_ns));
        }
        None
    }

    fn sample(
        &mut self,
        g: &Pending,
        accel: Option<[f64; 3]>,
        magn: Option<[f64; 3]>,
    ) -> MargSample {
        let nan = [f64::NAN; 3];
        let mut bits = 0;
        let gyro = match g.scan.gyro {
            Some(v) => {
                bits |= validity::GYRO;
                device::apply(&self.body, v)
            }
            None => nan,
        };
        let accel = match accel {
            Some(v) => {
                bits |= validity::ACCEL;
                device::apply(&self.body, v)
            }
            None => nan,
        };
        let mag = match magn {
            Some(v) => {
                bits |= validity::MAG;
                self.counts.magn_published += 1;
                device::apply(&self.body, v)
            }
            None => nan,
        };
        if self.restart {
            bits |= validity::STREAM_START;
            self.restart = false;
        }
        MargSample {
            seq: 0,
            t_sample_ns: g.t_ns.max(0) as u64,
            t_publish_ns: 0,
            period_ns: self.period_ns.unwrap_or(0),
            gyro_rad_s: gyro,
            specific_force_m_s2: accel,
            mag_ut: mag,
            truth_q_body_to_ned: [f64::NAN; 4],
            validity: bits,
            reserved: 0,
        }
    }

    /// `--reopen`: the devices closed (their settings put back), then set up and started
    /// again once they are back. False when told to stop first.
    fn reopen(&mut self, e: &IioError, running: &dyn Fn() -> bool) -> bool {
        eprintln!("margbus-ingest: {e}; waiting for it to come back (--reopen)");
        self.devs.clear();
        self.gyro_q.clear();
        self.accel_q.clear();
        self.magn_q.clear();
        self.last_gyro_t = None;
        loop {
            if !running() {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
            match self.open_devices().and_then(|()| self.start_devices()) {
                Ok(()) => break,
                Err(e) if e.missing => self.devs.clear(),
                Err(e) => {
                    eprintln!("margbus-ingest: reopening: {e}");
                    self.devs.clear();
                }
            }
        }
        self.counts.reopened += 1;
        self.restart = true;
        eprintln!("margbus-ingest: back: {}", self.describe());
        true
    }
}

/// The gyro drives the stream: each sample is due as it is assembled. The buffers are
/// enabled in `start`, once the subscribers are there, so nothing is captured before anyone
/// listens. A device that goes away ends the stream with its error, or with `--reopen` is
/// waited for.
impl SampleSource for Iio {
    fn kind(&self) -> &'static str {
        "iio"
    }

    fn period_ns(&self) -> Option<u64> {
        None
    }

    fn start(&mut self, running: &dyn Fn() -> bool) -> Result<(), Error> {
        match self.start_devices() {
            Ok(()) => Ok(()),
            Err(e) if e.missing && self.args.reopen => {
                self.stopped = !self.reopen(&e, running);
                Ok(())
            }
            Err(e) => Err(e.into()),
        }
    }

    fn next(&mut self, _: u64, running: &dyn Fn() -> bool) -> Result<Option<Next>, Error> {
        while !self.stopped {
            if let Some((sample, t_ns)) = self.pop_ready() {
                self.last_t_ns = t_ns;
                return Ok(Some(Next {
                    sample,
                    due_ns: None,
                }));
            }
            if !running() {
                break;
            }
            // short while a gyro scan waits for its accelerometer scan
            let timeout = if self.gyro_q.is_empty() { 50 } else { 1 };
            match self.pump(timeout) {
                Ok(()) => {}
                Err(e) if e.missing && self.args.reopen => self.stopped = !self.reopen(&e, running),
                Err(e) => return Err(e.into()),
            }
        }
        Ok(None)
    }

    fn published(&mut self, t_publish_ns: u64) {
        if t_publish_ns >= self.last_t_ns.max(0) as u64 {
            self.added_latency
                .record(t_publish_ns - self.last_t_ns as u64);
        }
    }

    fn report(&self, summary: &mut summary::Ingest) {
        summary.iio = Some(self.counts.clone());
        summary.rates_hz = self
            .rates
            .iter()
            .map(|(device, rate_hz)| summary::DeviceRate {
                device: device.clone(),
                rate_hz: *rate_hz,
            })
            .collect();
    }

    fn stages(&self) -> Vec<&Stage> {
        vec![&self.added_latency]
    }
}

/// A device's error as the process reports it: the file and what went wrong there.
impl From<IioError> for Error {
    fn from(e: IioError) -> Error {
        Error::content(e.file, e.message)
    }
}

/// `margbus iio list`: every IIO device of a tree with its channels, scales and rates.
pub fn list(sysfs: &Path) -> Result<String, IioError> {
    use std::fmt::Write;
    let devs = device::list_devices(sysfs)?;
    let mut out = String::new();
    if devs.is_empty() {
        let _ = writeln!(out, "no IIO devices in {}", sysfs.display());
    }
    for d in &devs {
        let _ = writeln!(out, "{}", d.describe());
        let rd = |f: &str| device::read_attr(&d.dir.join(f)).ok().flatten();
        if let Some(p) =
            device::sampling_frequency_file(&d.dir, &[Kind::Accel, Kind::AnglVel, Kind::Magn])
        {
            let now = device::read_attr(&p).ok().flatten().unwrap_or_default();
            let avail = device::read_attr(&p.with_file_name(format!(
                "{}_available",
                p.file_name().unwrap_or_default().to_string_lossy()
            )))
            .ok()
            .flatten();
            let _ = write!(out, "  rate {now} Hz");
            if let Some(a) = avail {
                let _ = write!(out, " (available: {a})");
            }
            let _ = writeln!(out);
        }
        if let Some(t) = rd("trigger/current_trigger") {
            let _ = writeln!(out, "  trigger `{t}`");
        }
        if let Some(c) = rd("current_timestamp_clock") {
            let _ = writeln!(out, "  timestamp clock {c}");
        }
        match device::buffer_dirs(d) {
            Err(e) => {
                let _ = writeln!(out, "  {}", e.message);
            }
            Ok((scan_dir, buf)) => {
                if let Some(en) = device::read_attr(&buf.join("enable")).ok().flatten() {
                    let _ = writeln!(out, "  buffer enabled {en}");
                }
                match device::channels(&scan_dir) {
                    Err(e) => {
                        let _ = writeln!(out, "  {e}");
                    }
                    Ok(chs) => {
                        for c in chs {
                            let _ = write!(out, "  [{}] {:<16} {}", c.index, c.name, c.ty);
                            if c.kind != Kind::Timestamp {
                                let t = c.kind.iio_name();
                                let scale = rd(&format!("{}_scale", c.name))
                                    .or_else(|| rd(&format!("in_{t}_scale")));
                                if let Some(s) = scale {
                                    let _ = write!(out, " scale {s}");
                                }
                            }
                            let _ = writeln!(out);
                        }
                    }
                }
            }
        }
        for k in [Kind::Accel, Kind::AnglVel, Kind::Magn] {
            if let Ok((m, Some(p))) = device::mount_matrix(&d.dir, k) {
                if m != device::IDENTITY {
                    let _ = writeln!(
                        out,
                        "  mount matrix ({}) {m:?}",
                        p.file_name().unwrap_or_default().to_string_lossy()
                    );
                }
                break;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_board_to_body_rotation_is_one_of_the_24() {
        assert_eq!(parse_board_to_body("x,y,z").unwrap(), device::IDENTITY);
        let m = parse_board_to_body("y,x,-z").unwrap();
        assert_eq!(device::apply(&m, [1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        let mirror = parse_board_to_body("x,y,-z").unwrap_err();
        assert!(
            matches!(&mirror, margbus_runtime::Error::Value { what, why, .. }
                if what == "--board-to-body" && why.contains("mirror")),
            "{mirror}"
        );
        assert!(parse_board_to_body("x,x,z")
            .unwrap_err()
            .to_string()
            .contains("once"));
        assert!(parse_board_to_body("x,y").is_err());
        assert!(parse_board_to_body("x,y,w").is_err());
        let mut n = 0;
        for a in ["x", "y", "z", "-x", "-y", "-z"] {
            for b in ["x", "y", "z", "-x", "-y", "-z"] {
                for c in ["x", "y", "z", "-x", "-y", "-z"] {
                    n += parse_board_to_body(&format!("{a},{b},{c}")).is_ok() as usize;
                }
            }
        }
        assert_eq!(n, 24);
    }
}
