//! The filter core on a Cortex-M4F, as the seed paper ran it: AFCF, afcf-plus and the EKF
//! of `margbus-filters`, each in f32 (the M4F's FPU) and in f64 (software floating point),
//! built for `thumbv7em-none-eabihf` and run on qemu's `mps2-an386` machine. The golden AFCF
//! vectors (`golden_100hz.csv`, 301 samples at 100 Hz) are checked in both precisions;
//! afcf-plus and the EKF must give unit quaternions and agree across precisions. Output and
//! the exit status go through semihosting. With qemu's `-icount shift=0` (one instruction per
//! virtual nanosecond) SysTick's count gives the instructions per update; each measured loop
//! starts with a call of [`mark`], so that an execution trace splits into the loops
//! (`bench/cortex-m4/cycles.py` turns it into cycles).
//!
//! No runtime crate: the vector table and the reset handler are the few lines below.
#![no_std]
#![no_main]

use core::fmt::Write;
use margbus_filters::{afcf, ekf, plus, Afcf, AfcfPlus, AttitudeFilter, Ekf, Real, Vec3};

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

/// Where a measured loop starts (`phase` > 0) and ends (0): the trace's phase boundaries. Never inlined, so it has one
/// address; `black_box` keeps the call.
#[inline(never)]
#[no_mangle]
pub extern "C" fn mark(phase: u32) {
    core::hint::black_box(phase);
}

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

/// A golden row's gyro, specific force and field, in `R`.
fn inputs<R: Real>(r: &[f64; COLS]) -> [Vec3<R>; 3] {
    let v = |i: usize| Vec3::new(R::c(r[i]), R::c(r[i + 1]), R::c(r[i + 2]));
    [v(0), v(3), v(6)]
}

/// Updates measured per loop, after [`WARM`] that take each filter past its start. The `mix`
/// build, which qemu traces instruction by instruction for the cycle estimate, measures 40
/// (one slow period of afcf-plus at 2 kHz) after 8, and the EKF 8 after 8.
const UPDATES: usize = if cfg!(feature = "mix") { 40 } else { 256 };
const WARM: usize = if cfg!(feature = "mix") { 8 } else { 64 };
const EKF_UPDATES: usize = if cfg!(feature = "mix") { 8 } else { 256 };

/// SysTick ticks for `n` updates of `f` over the first 16 golden rows at interval `dt`,
/// after [`WARM`]; the loop is phase `phase` of a trace.
fn cost<R: Real>(f: &mut dyn AttitudeFilter<R>, dt: f64, n: usize, phase: u32) -> u32 {
    let rows: [[Vec3<R>; 3]; 16] = core::array::from_fn(|k| inputs(&row(k)));
    let dt = R::c(dt);
    let mut step = |k: usize| {
        let [w, a, m] = &rows[k % 16];
        core::hint::black_box(f.update(w, a, m, dt));
    };
    for k in 0..WARM {
        step(k);
    }
    mark(phase);
    let t = ticks_per_update(&mut step, n);
    mark(0);
    t
}

/// The largest component difference from the golden AFCF quaternions, over all 301 rows.
fn golden_afcf<R: Real>(n: usize) -> f64 {
    let mut f = afcf_in::<R>();
    let mut worst = 0.0f64;
    for k in 0..n {
        let r = row(k);
        let [w, a, m] = inputs::<R>(&r);
        let q = f.update(&w, &a, &m, R::c(0.01)).q.to_array();
        for i in 0..4 {
            let d = q[i].to_f64() - r[9 + i];
            worst = worst.max(if d < 0.0 { -d } else { d });
        }
    }
    worst
}

/// The 301 golden rows through `f` at 100 Hz: every output's `| |q|² − 1 |` (the largest), and
/// its quaternions in f64, for the other precision to be compared with.
fn outputs<R: Real>(f: &mut dyn AttitudeFilter<R>, q: &mut [[f64; 4]; 301]) -> f64 {
    let mut worst = 0.0f64;
    for (k, out) in q.iter_mut().enumerate() {
        let [w, a, m] = inputs::<R>(&row(k));
        let e = f.update(&w, &a, &m, R::c(0.01)).q;
        let n2 = e.norm_squared().to_f64() - 1.0;
        worst = worst.max(if n2 < 0.0 { -n2 } else { n2 });
        *out = e.to_array().map(|x| x.to_f64());
    }
    worst
}

/// The largest angle (degrees) between two runs' quaternions, sign-blind.
fn largest_angle(a: &[[f64; 4]; 301], b: &[[f64; 4]; 301]) -> f64 {
    let mut worst = 0.0f64;
    for (p, q) in a.iter().zip(b) {
        let dot =
            |a: &[f64; 4], b: &[f64; 4]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
        // normalised: an f32 quaternion's norm is 1 only to ~1e-7, which alone reads as 0.1°
        let d = dot(p, q) / margbus_filters::math::sqrt(dot(p, p) * dot(q, q));
        let d = if d < 0.0 { -d } else { d };
        // 2 acos(d) ≈ 2 sqrt(2 (1 − d)) for d near 1 (no libm call needed for a check)
        let x = if d < 1.0 { 2.0 * (1.0 - d) } else { 0.0 };
        worst = worst.max(2.0 * margbus_filters::math::sqrt(x) * 180.0 / core::f64::consts::PI);
    }
    worst
}

/// Golden AFCF rows within this of the reference in f64 (the reference is f64 too).
const GOLDEN_TOL_F64: f64 = 1e-9;
/// ... and in f32: the filter's memory (1/μ = 100 samples at the golden gain 0.01) times
/// 16 ulp of a component below 1 (2⁻²⁴ each) per update, 1e-4. An error the filter carries
/// over from earlier samples decays by 1 − μ per sample, so rounding of up to 16 ulp per
/// update adds up to at most 16 ulp / μ; the inputs' own rounding to f32 is within it.
const GOLDEN_TOL_F32: f64 = 100.0 * 16.0 / 16_777_216.0;
/// `| |q|² − 1 |` of every output: the filters' own numeric guard in each precision.
const UNIT_TOL: [f64; 2] = [1e-9, 2e-5];

fn main() -> ! {
    let mut c = Console {
        buf: [0; 256],
        len: 0,
    };
    let n = GOLDEN.len() / (COLS * 8);
    let mut ok = n == 301;
    let _ = writeln!(
        c,
        "margbus-filters on Cortex-M4F (mps2-an386): {n} golden rows"
    );
    let cal = calibration_ticks();
    let _ = writeln!(c, "calibration: 200000 instructions = {cal} SysTick ticks");
    let mut phase = 0;
    let mut next = || {
        phase += 1;
        phase
    };
    // the golden AFCF vectors in each precision
    // (not in the traced build: the checks would be most of its trace)
    if cfg!(all(feature = "afcf", not(feature = "mix"))) {
        if cfg!(feature = "f64") {
            ok &= golden(&mut c, "f64", golden_afcf::<f64>(n), GOLDEN_TOL_F64);
        }
        if cfg!(feature = "f32") {
            ok &= golden(&mut c, "f32", golden_afcf::<f32>(n), GOLDEN_TOL_F32);
        }
    }
    // afcf-plus and the EKF: unit outputs, and f32 within 0.02° of f64
    if cfg!(all(feature = "f32", feature = "f64", not(feature = "mix"))) {
        let mut q64 = [[0.0; 4]; 301];
        let mut q32 = [[0.0; 4]; 301];
        for name in ["afcf-plus", "ekf"] {
            let (n64, n32) = match name {
                "afcf-plus" if cfg!(feature = "plus") => (
                    outputs(&mut plus_in::<f64>(), &mut q64),
                    outputs(&mut plus_in::<f32>(), &mut q32),
                ),
                "ekf" if cfg!(feature = "ekf") => (
                    outputs(&mut ekf_in::<f64>(), &mut q64),
                    outputs(&mut ekf_in::<f32>(), &mut q32),
                ),
                _ => continue,
            };
            let a = largest_angle(&q64, &q32);
            ok &= n64 <= UNIT_TOL[0] && n32 <= UNIT_TOL[1] && a < 0.02;
            let _ = writeln!(
                c,
                "{name}: 301 updates, | |q|^2 - 1 | at most {n64:e} (f64), {n32:e} (f32); \
                 f32 within {a:.6} deg of f64 (limit 0.02)"
            );
        }
    }
    // the cost of each, in each precision (the loops in the order of the trace's phases)
    let mut report = |name: &str, tag: &str, dt: f64, n: usize, t: u32| {
        let _ = writeln!(
            c,
            "{name}/{tag}: {t} SysTick ticks for {n} updates at dt {dt} s"
        );
    };
    for dt in [0.01, 0.0005] {
        if cfg!(feature = "afcf") {
            both(
                "afcf",
                dt,
                UPDATES,
                &mut report,
                &mut next,
                afcf_in,
                afcf_in,
            );
        }
        if cfg!(feature = "plus") {
            both(
                "afcf-plus",
                dt,
                UPDATES,
                &mut report,
                &mut next,
                plus_in,
                plus_in,
            );
        }
    }
    if cfg!(feature = "ekf") {
        both(
            "ekf",
            0.01,
            EKF_UPDATES,
            &mut report,
            &mut next,
            ekf_in,
            ekf_in,
        );
    }
    let _ = writeln!(c, "{}", if ok { "PASS" } else { "FAIL" });
    c.flush();
    exit(ok)
}

/// [`cost`] of one filter in f32 then in f64 (each if its feature is on), reported.
fn both<A: AttitudeFilter<f32>, B: AttitudeFilter<f64>>(
    name: &str,
    dt: f64,
    n: usize,
    report: &mut dyn FnMut(&str, &str, f64, usize, u32),
    next: &mut dyn FnMut() -> u32,
    in_f32: fn() -> A,
    in_f64: fn() -> B,
) {
    if cfg!(feature = "f32") {
        report(name, "f32", dt, n, cost(&mut in_f32(), dt, n, next()));
    }
    if cfg!(feature = "f64") {
        report(name, "f64", dt, n, cost(&mut in_f64(), dt, n, next()));
    }
}

/// Prints a golden check; true if it passed.
fn golden(c: &mut Console, tag: &str, worst: f64, tol: f64) -> bool {
    let _ = writeln!(
        c,
        "afcf/{tag}: golden worst component difference {worst:e} (limit {tol:e})"
    );
    worst <= tol
}

/// AFCF as the paper runs it and the golden file was made (per-sample gains 0.01, the
/// spec's defaults), in `R`.
fn afcf_in<R: Real>() -> Afcf<R> {
    let p = afcf::Params {
        scale_with_dt: false,
        ..afcf::Params::spec()
    };
    Afcf::in_precision(p).unwrap_or_else(|_| exit(false))
}

/// afcf-plus with its defaults, in `R`.
fn plus_in<R: Real>() -> AfcfPlus<R> {
    AfcfPlus::in_precision(plus::Params::default()).unwrap_or_else(|_| exit(false))
}

/// The comparison EKF with its defaults, in `R`.
fn ekf_in<R: Real>() -> Ekf<R> {
    Ekf::in_precision(ekf::Params::default()).unwrap_or_else(|_| exit(false))
}
