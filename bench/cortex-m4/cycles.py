#!/usr/bin/env python3
"""Cycles per update on a Cortex-M4F, estimated from the executed instruction mix.

qemu counts instructions, not cycles. This reads qemu's execution trace of the `mix` image
(`-singlestep -d exec,nochain`: one line per executed instruction, with its address), the
image's disassembly (llvm-objdump) and the image's own output (which names each measured
loop), and charges each executed instruction the cycles the Cortex-M4 Technical Reference
Manual (r0p1, tables 3-1 and 7-1) gives it:

  data processing, IT, MUL, long multiplies, VMOV (one register), VADD/VSUB/VMUL/VNMUL,
  VABS/VNEG/VCMP/VCVT/VMRS ........................................ 1
  MLA/MLS, LDR/STR (1 when it follows another single load or store: the M4 pipelines
  them), VLDR/VSTR, VMOV of two registers ......................... 2
  LDRD/STRD ........................................................ 3
  LDM/STM/PUSH/POP, VLDM/VSTM/VPUSH/VPOP ........................... 1 + registers
  VMLA/VMLS/VNMLA/VNMLS/VFMA/VFMS .................................. 3
  VDIV/VSQRT ....................................................... 14
  SDIV/UDIV ........................................................ 12 (the TRM's 2-12: the worst)
  a taken branch, BL/BLX/BX, a load or POP into PC ................. + P = 3 (the TRM's 1-3: the worst)

Wait states are zero (code and data in the board's SRAM, as on a 168 MHz part running from
its flash accelerator's cache); the estimate is an upper bound in every choice the manual
leaves open. Usage: cycles.py IMAGE TRACE OUTPUT  (TRACE may be a FIFO).
"""
import re
import subprocess
import sys
import time

P = 3  # pipeline refill after a taken branch

LOADSTORE1 = re.compile(r"^(ldr|str)(b|h|sb|sh|ex|exb|exh)?(\.w)?$")
DOUBLE = re.compile(r"^(ldrd|strd)(\.w)?$")
MULTI = re.compile(r"^(ldm|stm|push|pop)(db|ia)?(\.w)?$")
VMULTI = re.compile(r"^(vldm|vstm|vpush|vpop)(db|ia)?(\.\d+)?$")
BRANCH = re.compile(r"^(b|bl|blx|bx|cbz|cbnz|tbb|tbh)(eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le|al)?(\.w)?$")
CLASSES = ("integer", "load/store", "branch", "fp", "fp divide/sqrt")


def regs(operands):
    """How many registers a register list `{r4, r5, lr}` or `{d8-d15}` names."""
    m = re.search(r"\{([^}]*)\}", operands)
    if not m:
        return 1
    n = 0
    for part in m.group(1).split(","):
        part = part.strip()
        r = re.match(r"([a-z]+)(\d+)\s*-\s*[a-z]+(\d+)", part)
        n += int(r.group(3)) - int(r.group(2)) + 1 if r else 1
    # a double register moves two words
    return n * 2 if "d" in m.group(1) and "s" not in m.group(1) else n


def classify(mn, ops):
    """(base cycles, class, is a single load/store, writes pc) of one instruction."""
    base = mn.split(".")[0] if not mn.startswith("v") else mn
    writes_pc = "pc" in ops.split(",")[0] or (MULTI.match(mn) and "pc" in ops)
    if BRANCH.match(mn):
        return 1, "branch", False, True
    if VMULTI.match(mn):
        return 1 + regs(ops), "fp", False, False
    if mn.startswith("vdiv") or mn.startswith("vsqrt"):
        return 14, "fp divide/sqrt", False, False
    if re.match(r"^v(n?ml[as]|f[n]?m[as])", mn):
        return 3, "fp", False, False
    if mn.startswith("vldr") or mn.startswith("vstr"):
        return 2, "fp", False, False
    if mn.startswith("vmov"):
        # two core registers, or a double from/to two core registers
        return (2 if ops.count(",") >= 2 else 1), "fp", False, False
    if mn.startswith("v"):
        return 1, "fp", False, False
    if DOUBLE.match(mn):
        return 3, "load/store", False, False
    if MULTI.match(mn):
        return 1 + regs(ops), "load/store", False, bool(writes_pc)
    if LOADSTORE1.match(mn):
        return 2, "load/store", True, bool(writes_pc)
    if base in ("sdiv", "udiv"):
        return 12, "integer", False, False
    if base in ("mla", "mls"):
        return 2, "integer", False, False
    return 1, "integer", False, bool(writes_pc)


def disassembly(image):
    """address -> (mnemonic, operands, length in bytes)."""
    out = subprocess.run(
        ["/usr/lib/llvm-22/bin/llvm-objdump", "-d", "--no-show-raw-insn", image],
        check=True, capture_output=True, text=True).stdout
    rows = []
    for line in out.splitlines():
        m = re.match(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$", line)
        if m:
            rows.append((int(m.group(1), 16), m.group(2), m.group(3).split("@")[0].strip()))
    table = {}
    for i, (a, mn, ops) in enumerate(rows):
        nxt = rows[i + 1][0] if i + 1 < len(rows) else a + 2
        table[a] = (mn, ops, nxt - a if 0 < nxt - a <= 4 else 2)
    return table


# afcf-plus's f32 update at 2 kHz may take at most this many estimated cycles
CYCLES_TARGET = 5200


def main():
    image, trace, output = sys.argv[1:4]
    table = disassembly(image)
    names = subprocess.run(
        ["/usr/lib/llvm-22/bin/llvm-nm", image], check=True, capture_output=True,
        text=True).stdout
    mark = int(next(l.split()[0] for l in names.splitlines() if l.endswith(" mark")), 16) & ~1
    # phases alternate: a loop (between its `mark(k)` and the `mark(0)` after it), then
    # what runs between loops
    phase = -1
    inside = False
    stats = []
    prev_pc = None
    prev = None  # (cycles, class, single load/store, writes pc, pc, length)
    unknown = 0

    def settle(next_pc):
        # charge the previous instruction, now that the next address says if it branched
        cyc, cls, _, wpc, pc, ln = prev
        if wpc and next_pc != pc + ln:
            cyc += P
        s = stats[phase]
        s["cycles"] += cyc
        s["insns"] += 1
        s["mix"][cls] = s["mix"].get(cls, 0) + 1

    with open(trace) as f:
        for line in f:
            m = re.search(r"\[[0-9a-f]+/([0-9a-f]+)/", line)
            if not m:
                continue
            pc = int(m.group(1), 16)
            if pc == mark:
                if prev is not None and inside:
                    settle(pc)
                prev = None
                inside = not inside
                if inside:
                    phase += 1
                    stats.append({"cycles": 0, "insns": 0, "mix": {}})
                continue
            if not inside:
                continue
            ins = table.get(pc)
            if ins is None:
                unknown += 1
                continue
            mn, ops, ln = ins
            cyc, cls, single, wpc = classify(mn, ops)
            if prev is not None:
                settle(pc)
                if single and prev[2]:
                    cyc = 1  # pipelined behind the previous load/store
            prev = (cyc, cls, single, wpc, pc, ln)
    # the image's output names the loops, in order (read once the trace has ended: qemu has
    # exited and the output is complete)
    for _ in range(300):
        text = open(output).read()
        if re.search(r"^(PASS|FAIL)$", text, re.M):
            break
        time.sleep(0.1)
    loops = [m.groups() for m in re.finditer(
        r"^([a-z-]+)/(f32|f64): \d+ SysTick ticks for (\d+) updates at dt ([0-9.]+) s$",
        text, re.M)]
    if len(stats) != len(loops):
        sys.exit(f"cycles.py: {len(stats)} traced loops, {len(loops)} named in the output")
    print("| filter | precision | dt s | instructions per update (traced) | estimated cycles "
          "per update | µs at 168 MHz | mix: integer / load-store / branch / FP / FP div-sqrt |")
    print("|---|---|---:|---:|---:|---:|---|")
    for (name, prec, n, dt), s in zip(loops, stats):
        n = int(n)
        tot = sum(s["mix"].values()) or 1
        mix = " / ".join(f"{100 * s['mix'].get(c, 0) / tot:.0f} %" for c in CLASSES)
        print(f"| {name} | {prec} | {dt} | {s['insns'] / n:.0f} | {s['cycles'] / n:.0f} "
              f"| {s['cycles'] / n / 168:.3f} | {mix} |")
    if unknown:
        print(f"({unknown} traced instructions outside the disassembly)")
    # the target (docs/arm.md): afcf-plus in f32 at 2 kHz within half the paper's AFCF
    # update (0.062 ms at 168 MHz, about 10 400 cycles)
    for (name, prec, n, dt), s in zip(loops, stats):
        if (name, prec, float(dt)) == ("afcf-plus", "f32", 0.0005):
            c = s["cycles"] / int(n)
            if c > CYCLES_TARGET:
                sys.exit(f"cycles.py: afcf-plus f32 at 2 kHz takes {c:.0f} cycles per update, "
                         f"over the target of {CYCLES_TARGET}")
            break
    else:
        sys.exit("cycles.py: no afcf-plus f32 loop at dt 0.0005 s in the output")


if __name__ == "__main__":
    main()
