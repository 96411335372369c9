//! The chips behind the real kernel's drivers in the guest test (`tests/kernel/`): i2c-stub
//! holds a BMI160 (0x68) and an AK8975 (0x0c) as register files, and this program plays the
//! chips' part through `/dev/i2c-N`.
//!
//! - `preset`: the registers the drivers read when they probe (chip ids, the datasheets'
//!   reset values of the range and rate registers, the AK8975's fuse ROM and data-ready bit).
//! - `feed`: a BROAD trial, quantized with the scales the drivers report in sysfs, written
//!   into the data registers in each chip's layout: gyro and accelerometer in one 12-byte
//!   block at 0x0C, the field in one 6-byte block at 0x03. In step with the trigger: the next
//!   row is written once the ingest has published the current one (it subscribes to
//!   `margbus/marg`), or after `--stall-ms` without it (a device unbound).
//!
//! What it wrote goes to `--out` (`written.csv`: row, raw registers; `feeder.json`: scales and
//! counts), for the test on the host to compare with what the ingest published.

use clap::{Parser, Subcommand};
use margbus_publisher::iio::device;
use std::io::Write;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const BMI160: u16 = 0x68;
const AK8975: u16 = 0x0c;
/// BMI160 data: gyro x, y, z then accelerometer x, y, z, s16 little-endian.
const BMI160_DATA: u8 = 0x0c;
/// AK8975 data: HXL … HZH, s16 little-endian, ±4095.
const AK8975_DATA: u8 = 0x03;
const AK8975_RANGE: i64 = 4095;

#[derive(Parser)]
#[command(about = "Plays a BMI160 and an AK8975 on i2c-stub for the real-kernel IIO test")]
struct Cli {
    /// The i2c-stub bus (`/dev/i2c-N`).
    #[arg(long, default_value_t = 0)]
    bus: u32,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The registers the drivers read when they probe.
    Preset,
    /// A BROAD trial into the data registers, in step with the ingest.
    Feed(FeedArgs),
}

#[derive(clap::Args)]
struct FeedArgs {
    /// The iceoryx2 domain the ingest publishes on.
    #[arg(long)]
    domain: String,
    /// The recording (`../shared/data` CSV layout).
    #[arg(long)]
    trial: PathBuf,
    /// Rows from this time, s.
    #[arg(long, default_value_t = 0.0)]
    from_s: f64,
    /// At most this many rows.
    #[arg(long)]
    rows: usize,
    /// Write the next row after this long without the current one published, ms.
    #[arg(long, default_value_t = 200)]
    stall_ms: u64,
    /// The IIO devices' sysfs directory (for the drivers' scales).
    #[arg(long, default_value = "/sys/bus/iio/devices")]
    sysfs: PathBuf,
    /// Directory for `written.csv` and `feeder.json`.
    #[arg(long)]
    out: PathBuf,
}

/// `/dev/i2c-N`, talking SMBus to one address at a time.
struct Bus {
    f: std::fs::File,
}

// linux/i2c-dev.h and linux/i2c.h
const I2C_SLAVE_FORCE: libc::c_ulong = 0x0706;
const I2C_SMBUS: libc::c_ulong = 0x0720;
const I2C_SMBUS_WRITE: u8 = 0;
const I2C_SMBUS_BYTE_DATA: u32 = 2;
const I2C_SMBUS_I2C_BLOCK_DATA: u32 = 8;

#[repr(C)]
struct SmbusIoctl {
    read_write: u8,
    command: u8,
    size: u32,
    data: *mut [u8; 34],
}

impl Bus {
    fn open(bus: u32) -> Result<Bus, String> {
        let p = format!("/dev/i2c-{bus}");
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&p)
            .map_err(|e| format!("{p}: {e} (modprobe i2c-dev i2c-stub)"))?;
        Ok(Bus { f })
    }

    /// An SMBus write of `bytes` at register `reg` of `addr` (one byte: byte data; more: an
    /// I2C block, one transfer, so a driver's read sees all of it or none).
    fn write(&self, addr: u16, reg: u8, bytes: &[u8]) -> Result<(), String> {
        assert!(!bytes.is_empty() && bytes.len() <= 32);
        let fd = self.f.as_raw_fd();
        // SAFETY: I2C_SLAVE_FORCE takes the address by value. Forced: the address belongs to
        // a bound driver, and the stub is the chip we play.
        if unsafe { libc::ioctl(fd, I2C_SLAVE_FORCE, libc::c_ulong::from(addr)) } < 0 {
            return Err(format!(
                "I2C_SLAVE_FORCE 0x{addr:02x}: {}",
                std::io::Error::last_os_error()
            ));
        }
        let mut data = [0u8; 34];
        let size = if bytes.len() == 1 {
            data[0] = bytes[0];
            I2C_SMBUS_BYTE_DATA
        } else {
            data[0] = bytes.len() as u8;
            data[1..=bytes.len()].copy_from_slice(bytes);
            I2C_SMBUS_I2C_BLOCK_DATA
        };
        let mut args = SmbusIoctl {
            read_write: I2C_SMBUS_WRITE,
            command: reg,
            size,
            data: &mut data,
        };
        // SAFETY: `args` points at a live i2c_smbus_data-sized buffer for the call's length.
        if unsafe { libc::ioctl(fd, I2C_SMBUS, &mut args) } < 0 {
            return Err(format!(
                "SMBus write 0x{addr:02x} reg 0x{reg:02x}: {}",
                std::io::Error::last_os_error()
            ));
        }
        Ok(())
    }
}

/// What the drivers read at probe: on a real chip these are its reset values and ROM.
fn preset(bus: &Bus) -> Result<(), String> {
    let regs: [(u16, u8, u8); 10] = [
        (BMI160, 0x00, 0xd1), // CHIP_ID
        (BMI160, 0x40, 0x28), // ACC_CONF: 100 Hz (reset value)
        (BMI160, 0x41, 0x03), // ACC_RANGE: ±2 g (reset value)
        (BMI160, 0x42, 0x28), // GYR_CONF: 100 Hz (reset value)
        (BMI160, 0x43, 0x00), // GYR_RANGE: ±2000 °/s (reset value)
        (AK8975, 0x00, 0x48), // WIA
        (AK8975, 0x02, 0x01), // ST1: data ready (the driver polls it after each start)
        (AK8975, 0x10, 0x80), // ASAX: sensitivity adjustment 1.0
        (AK8975, 0x11, 0x80), // ASAY
        (AK8975, 0x12, 0x80), // ASAZ
    ];
    for (addr, reg, v) in regs {
        bus.write(addr, reg, &[v])?;
    }
    Ok(())
}

fn scale_of(dir: &Path, file: &str) -> Result<f64, String> {
    let p = dir.join(file);
    let s = device::read_attr(&p)
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("{}: missing", p.display()))?;
    s.parse()
        .map_err(|_| format!("{}: `{s}` is not a number", p.display()))
}

/// The raw count the driver turns into `v` with `scale`, clamped to the chip's range.
fn quantize(v: f64, scale: f64, range: i64, clipped: &mut u64) -> i16 {
    let r = (v / scale).round() as i64;
    if r.abs() > range {
        *clipped += 1;
    }
    r.clamp(-range, range) as i16
}

struct Scales {
    gyro: f64,
    accel: f64,
    /// gauss per count, per axis
    magn: [f64; 3],
}

fn feed(bus: &Bus, a: &FeedArgs) -> Result<serde_json::Value, String> {
    let (domain, trial, from_s, rows) = (&a.domain, &a.trial, a.from_s, a.rows);
    let (stall, sysfs, out) = (Duration::from_millis(a.stall_ms), &a.sysfs, &a.out);
    let imu = device::find(sysfs, "bmi160").map_err(|e| e.to_string())?;
    let mag = device::find(sysfs, "ak8975").map_err(|e| e.to_string())?;
    let sc = Scales {
        gyro: scale_of(&imu.dir, "in_anglvel_scale")?,
        accel: scale_of(&imu.dir, "in_accel_scale")?,
        magn: [
            scale_of(&mag.dir, "in_magn_x_scale")?,
            scale_of(&mag.dir, "in_magn_y_scale")?,
            scale_of(&mag.dir, "in_magn_z_scale")?,
        ],
    };
    let rec = margbus_publisher::read_recording(trial).map_err(|e| e.to_string())?;
    let mut clipped = 0u64;
    let raw: Vec<[i16; 9]> = rec
        .rows
        .iter()
        .filter(|r| r.t_s >= from_s)
        .take(rows)
        .map(|r| {
            let (g, a, m) = (
                <[f64; 3]>::from(r.gyro_rad_s),
                <[f64; 3]>::from(r.accel_m_s2),
                <[f64; 3]>::from(r.mag_ut),
            );
            let mut q = [0i16; 9];
            for i in 0..3 {
                q[i] = quantize(g[i], sc.gyro, i16::MAX as i64, &mut clipped);
                q[3 + i] = quantize(a[i], sc.accel, i16::MAX as i64, &mut clipped);
                // µT → gauss
                q[6 + i] = quantize(m[i] * 0.01, sc.magn[i], AK8975_RANGE, &mut clipped);
            }
            q
        })
        .collect();
    if raw.is_empty() {
        return Err(format!("{}: no rows from {from_s} s", trial.display()));
    }

    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(out.join("written.csv")).map_err(|e| e.to_string())?,
    );
    writeln!(w, "row,gx,gy,gz,ax,ay,az,mx,my,mz").map_err(|e| e.to_string())?;
    let write_row = |k: usize, w: &mut std::io::BufWriter<std::fs::File>| -> Result<(), String> {
        let q = &raw[k];
        let mut imu = [0u8; 12];
        for i in 0..6 {
            imu[2 * i..2 * i + 2].copy_from_slice(&q[i].to_le_bytes());
        }
        let mut field = [0u8; 6];
        for i in 0..3 {
            field[2 * i..2 * i + 2].copy_from_slice(&q[6 + i].to_le_bytes());
        }
        bus.write(AK8975, AK8975_DATA, &field)?;
        bus.write(BMI160, BMI160_DATA, &imu)?;
        let v: Vec<String> = q.iter().map(|x| x.to_string()).collect();
        writeln!(w, "{k},{}", v.join(",")).map_err(|e| e.to_string())
    };

    // the first row is in the registers before the ingest can start (it waits for this
    // subscriber)
    let (mut k, mut stalls, mut repeats, mut other) = (0usize, 0u64, 0u64, 0u64);
    write_row(0, &mut w)?;
    let node = margbus_msg::node(domain, "margbus-i2c-feeder").map_err(|e| e.to_string())?;
    let marg = margbus_msg::open_marg(&node).map_err(|e| e.to_string())?;
    let sub = marg.subscriber().map_err(|e| e.to_string())?;
    let listener = marg.listener().map_err(|e| e.to_string())?;
    let mut since = Instant::now();
    let mut seen_any = false;
    while !margbus_runtime::termination_requested() {
        let mut advance = false;
        while let Ok(Some(s)) = sub.receive() {
            seen_any = true;
            let g: Vec<i64> = s
                .payload()
                .gyro_rad_s
                .iter()
                .map(|v| (v / sc.gyro).round() as i64)
                .chain(
                    s.payload()
                        .specific_force_m_s2
                        .iter()
                        .map(|v| (v / sc.accel).round() as i64),
                )
                .collect();
            let is = |row: &[i16; 9]| g.iter().zip(row).all(|(a, b)| *a == i64::from(*b));
            if is(&raw[k]) {
                advance = true;
            } else if k > 0 && is(&raw[k - 1]) {
                repeats += 1;
            } else {
                other += 1;
            }
        }
        // before the stream starts, the ingest is setting up: no stall counted
        if !advance && seen_any && since.elapsed() >= stall {
            advance = true;
            stalls += 1;
        }
        if advance {
            k += 1;
            if k == raw.len() {
                break;
            }
            write_row(k, &mut w)?;
            since = Instant::now();
        } else {
            // woken by the ingest's notification after each sample
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(5));
        }
    }
    w.flush().map_err(|e| e.to_string())?;
    Ok(serde_json::json!({
        "rows": raw.len(),
        "rows_written": if k == raw.len() { k } else { k + 1 },
        "clipped": clipped,
        "stalls": stalls,
        "repeats_seen": repeats,
        "other_seen": other,
        "scale": {
            "anglvel": sc.gyro,
            "accel": sc.accel,
            "magn": sc.magn,
        },
        "imu": imu.id,
        "magn": mag.id,
    }))
}

fn main() {
    let cli = Cli::parse();
    let r = Bus::open(cli.bus).and_then(|bus| match &cli.cmd {
        Cmd::Preset => preset(&bus),
        Cmd::Feed(a) => {
            let j = feed(&bus, a)?;
            eprintln!("margbus-i2c-feeder: {j}");
            std::fs::write(a.out.join("feeder.json"), format!("{j:#}\n")).map_err(|e| e.to_string())
        }
    });
    if let Err(e) = r {
        eprintln!("margbus-i2c-feeder: {e}");
        std::process::exit(1);
    }
}
