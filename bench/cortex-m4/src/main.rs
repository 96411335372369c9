//! The filter core on a Cortex-M4F, as the seed paper ran it: the golden AFCF vectors
//! (`golden_100hz.csv`, 301 samples at 100 Hz) through `margbus-filters` built for
//! `thumbv7em-none-eabihf`, checked against the reference quaternions, on qemu's
//! `mps2-an386` machine. Output and the exit status go through semihosting. With qemu's
//! `-icount shift=0` (one instruction per virtual nanosecond) SysTick's count gives the
//! instructions per update.
//!
//! No runtime crate: the vector table and the reset handler are the few lines below.
#![no_std]
#![no_main]

use core::fmt::Write;
#[cfg(feature = "afcf")]
use margbus_filters::afcf::{Afcf, Params};
#[cfg(feature = "plus")]
use margbus_filters::plus::{self, AfcfPlus};
#[allow(unused_imports)]
use margbus_filters::{AttitudeFilter, Quat, Vec3};

/// Rows of (gyro, force, field, AFCF reference q) as f64, from build.rs.
static GOLDEN: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/golden.bin"));
const COLS: usize = 13;

fn row(k: usize) -> [f64; COLS] {
    let mut r = [0.0; COLS];
    for (i, v) in r.iter_mut().enumerate() {
        let at = (k * COLS + i) * 8;
        let mut b = [0u8; 8];
        b.copy_from_slice(&GOLDEN[at..at + 8]);
        *v = f64::from_le_bytes(b);
    }
    r
}

// ---- semihosting (ARM's `bkpt 0xAB` calls) ----------------------------------------------

fn semihost(op: u32, arg: u32) -> u32 {
    let r: u32;
    // SAFETY: the semihosting call convention: r0 = operation, r1 = argument.
    unsafe {
        core::arch::asm!("bkpt 0xAB", inout("r0") op => r, in("r1") arg, options(nostack));
    }
    r
}

struct Console {
    buf: [u8; 256],
    len: usize,
}

impl Console {
    fn flush(&mut self) {
        self.buf[self.len] = 0;
        semihost(0x04, self.buf.as_ptr() as u32); // SYS_WRITE0
        self.len = 0;
    }
}

impl Write for Console {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for &b in s.as_bytes() {
            if self.len == self.buf.len() - 1 {
                self.flush();
            }
            self.buf[self.len] = b;
            self.len += 1;
        }
        Ok(())
    }
}

fn exit(ok: bool) -> ! {
    // SYS_EXIT with ADP_Stopped_ApplicationExit (qemu exits 0) or RunTimeErrorUnknown (1)
    semihost(0x18, if ok { 0x20026 } else { 0x20023 });
    loop {}
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    let mut c = Console {
        buf: [0; 256],
        len: 0,
    };
    let _ = writeln!(c, "panic");
    c.flush();
    exit(false)
}

// ---- SysTick: virtual time under -icount --------------------------------------------------

const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;

fn systick_start() {
    // SAFETY: the architecture's SysTick registers.
    unsafe {
        SYST_RVR.write_volatile(0x00FF_FFFF);
        SYST_CVR.write_volatile(0);
        SYST_CSR.write_volatile(0b101); // enable, processor clock, no interrupt
    }
}

fn systick_now() -> u32 {
    // SAFETY: as above; it counts down.
    unsafe { SYST_CVR.read_volatile() }
}

// ---- reset --------------------------------------------------------------------------------

extern "C" {
    static mut _sdata: u32;
    static mut _edata: u32;
    static _sidata: u32;
    static mut _sbss: u32;
    static mut _ebss: u32;
}

#[no_mangle]
#[link_section = ".text.reset"]
pub unsafe extern "C" fn reset() -> ! {
    // SAFETY: before anything else runs: copy .data, zero .bss, turn the FPU on (CPACR
    // CP10/CP11 full access), which the hard-float ABI needs before the first FP instruction.
    unsafe {
        let (mut d, mut s) = (&raw mut _sdata, &raw const _sidata);
        while d < &raw mut _edata {
            d.write_volatile(s.read());
            d = d.add(1);
            s = s.add(1);
        }
        let mut b = &raw mut _sbss;
        while b < &raw mut _ebss {
            b.write_volatile(0);
            b = b.add(1);
        }
        let cpacr = 0xE000_ED88 as *mut u32;
        cpacr.write_volatile(cpacr.read_volatile() | (0xF << 20));
        core::arch::asm!("dsb", "isb");
    }
    main()
}

/// The remaining vector entries: every exception stops the run as a failure.
#[link_section = ".vectors.rest"]
#[no_mangle]
#[used]
pub static REST: [unsafe extern "C" fn() -> !; 14] = [fault; 14];

unsafe extern "C" fn fault() -> ! {
    exit(false)
}

#[cfg_attr(not(any(feature = "afcf", feature = "plus")), allow(dead_code))]
fn ticks_per_update(run: &mut dyn FnMut(usize), n: usize) -> u32 {
    systick_start();
    let t0 = systick_now();
    for k in 0..n {
        run(k);
    }
    let t1 = systick_now();
    t0.wrapping_sub(t1) & 0x00FF_FFFF
}

/// SysTick ticks for a loop of exactly 200 000 instructions (100 000 × `subs; bne`): the
/// scale from ticks to instructions under `-icount`.
fn calibration_ticks() -> u32 {
    systick_start();
    let t0 = systick_now();
    // SAFETY: a register-only countdown loop.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) 100_000u32 => _,
            options(nomem, nostack),
        );
    }
    let t1 = systick_now();
    t0.wrapping_sub(t1) & 0x00FF_FFFF
}

/// One update of `f` with a golden row's gyro, specific force and field.
#[cfg_attr(not(any(feature = "afcf", feature = "plus")), allow(dead_code))]
fn update(f: &mut dyn AttitudeFilter, r: &[f64; COLS], dt: f64) -> margbus_filters::Estimate {
    f.update(
        &Vec3::new(r[0], r[1], r[2]),
        &Vec3::new(r[3], r[4], r[5]),
        &Vec3::new(r[6], r[7], r[8]),
        dt,
    )
}

/// SysTick ticks for 256 updates of `f` over the first 16 golden rows at interval `dt`,
/// after 64 updates that take it past its start.
#[cfg_attr(not(any(feature = "afcf", feature = "plus")), allow(dead_code))]
fn cost(f: &mut dyn AttitudeFilter, dt: f64) -> u32 {
    let rows: [[f64; COLS]; 16] = core::array::from_fn(row);
    let mut step = |k: usize| {
        core::hint::black_box(update(f, &rows[k % 16], dt));
    };
    for k in 0..64 {
        step(k);
    }
    ticks_per_update(&mut step, 256)
}

fn main() -> ! {
    let mut c = Console {
        buf: [0; 256],
        len: 0,
    };
    let n = GOLDEN.len() / (COLS * 8);
    #[allow(unused_mut)]
    let mut ok = n == 301;
    let _ = writeln!(
        c,
        "margbus-filters on Cortex-M4F (mps2-an386): {n} golden rows"
    );
    let cal = calibration_ticks();
    let _ = writeln!(c, "calibration: 200000 instructions = {cal} SysTick ticks");
    #[cfg(feature = "afcf")]
    {
        let p = Params {
            mu_a0: 0.01,
            mu_m0: 0.01,
            scale_with_dt: false,
            ..Params::spec()
        };
        let mut f = Afcf::new(p).unwrap_or_else(|_| exit(false));
        let mut worst = 0.0f64;
        for k in 0..n {
            let r = row(k);
            let e = update(&mut f, &r, 0.01);
            let q = e.q.to_array();
            for i in 0..4 {
                let d = q[i] - r[9 + i];
                worst = worst.max(if d < 0.0 { -d } else { d });
            }
        }
        ok &= worst <= 1e-9;
        let _ = writeln!(c, "afcf: worst component difference {worst:e} (limit 1e-9)");
        for dt in [0.01, 0.0005] {
            f.reset();
            let t = cost(&mut f, dt);
            let _ = writeln!(c, "afcf: {t} SysTick ticks for 256 updates at dt {dt} s");
        }
    }
    #[cfg(feature = "plus")]
    {
        let mut f = AfcfPlus::new(plus::Params::default()).unwrap_or_else(|_| exit(false));
        let mut valid = true;
        for k in 0..n {
            let r = row(k);
            let e = update(&mut f, &r, 0.01);
            let q = e.q.to_array();
            let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
            valid &= (n2 - 1.0) * (n2 - 1.0) < 1e-18;
        }
        ok &= valid;
        let _ = writeln!(c, "afcf-plus: {n} updates, every output unit: {valid}");
        for dt in [0.01, 0.0005] {
            f.reset();
            let t = cost(&mut f, dt);
            let _ = writeln!(
                c,
                "afcf-plus: {t} SysTick ticks for 256 updates at dt {dt} s"
            );
        }
    }
    let _ = writeln!(c, "{}", if ok { "PASS" } else { "FAIL" });
    c.flush();
    exit(ok)
}
