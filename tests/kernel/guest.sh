#!/bin/bash
# Runs in the guest (tests/kernel/run.sh boot OUT tests/kernel/guest.sh), as root, in the
# host's tree (read-only) with the binaries just built. i2c-stub plays a BMI160 and an
# AK8975 (margbus-i2c-feeder), their real drivers probe, and `margbus-ingest iio` reads them
# through two hrtimer triggers, an afcf-plus estimator and the logger beside it:
#   OUT/run:    a BROAD trial fed in step with the ingest; before.txt / after.txt: the
#               devices' buffer, trigger and clock files around the run
#   OUT/faults: the driver unbound mid-run and bound again, the ingest with --reopen
# The host's test (tests/tests/kernel.rs) checks what landed in OUT.
set -euo pipefail
# the processes write into the guest's tmpfs (a write through 9p costs a round trip to the
# host under emulation); copied to OUT at the end
OUT=/tmp/kernel
mkdir -p $OUT
B=$PWD/target/release
TRIAL=${KERNEL_TRIAL:-$PWD/../shared/data/broad/07_undisturbed_fast_rotation_B.csv}
IMU_HZ=${KERNEL_IMU_HZ:-200}
MAG_HZ=${KERNEL_MAG_HZ:-50}
ROWS=${KERNEL_ROWS:-3000}
SYS=/sys/bus/iio/devices

pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    cp -r "$OUT"/. "$GUEST_OUT"/
}
trap cleanup EXIT
bg() { "$@" & pids+=($!); }
# SIGTERM, then wait for it (each process writes its summary on the way out)
stop() { kill -TERM "$1" 2>/dev/null || true; wait "$1" || echo "guest: $1 exited $?"; }
step() { echo "== $(awk '{print $1}' /proc/uptime) s: $*"; }

step "modules"
modprobe i2c-dev
modprobe i2c-stub chip_addr=0x68,0x0c
modprobe iio-trig-hrtimer
modprobe bmi160_i2c
modprobe ak8975
mount -t configfs none /sys/kernel/config
"$B/margbus-i2c-feeder" preset
echo bmi160 0x68 > /sys/bus/i2c/devices/i2c-0/new_device
echo ak8975 0x0c > /sys/bus/i2c/devices/i2c-0/new_device
dev_of() { grep -lx "$1" $SYS/iio:device*/name | xargs dirname; }
# ±8 g: BROAD's fast trials go beyond the reset value's ±2 g
echo 0.002394 > "$(dev_of bmi160)/in_accel_scale"
"$B/margbus" iio list > "$OUT/iio-list.txt"
uname -r > "$OUT/kernel.txt"
echo "{\"imu_hz\": $IMU_HZ, \"magn_hz\": $MAG_HZ, \"rows\": $ROWS}" > "$OUT/settings.json"

# the files the ingest sets up and promises to put back (some end in a NUL)
rd() { tr -d '\0' < "$1"; }
snapshot() {
    for n in bmi160 ak8975; do
        d=$(dev_of $n)
        echo "$n buffer/enable $(rd "$d/buffer/enable")"
        echo "$n trigger/current_trigger $(rd "$d/trigger/current_trigger")"
        echo "$n current_timestamp_clock $(rd "$d/current_timestamp_clock")"
        for e in "$d"/scan_elements/*_en; do echo "$n ${e#"$d"/} $(rd "$e")"; done
    done
    echo "hrtimers $(ls /sys/kernel/config/iio/triggers/hrtimer | tr '\n' ' ')"
}

consumers() {  # domain out extra-estimator-args…
    local dom=$1 o=$2; shift 2
    bg "$B/margbus-logger" --domain "$dom" --attitude afcf-plus --out "$o" --no-mcap --csv
    logger=$!
    bg "$B/margbus-estimator" --domain "$dom" --filter afcf-plus --out "$o" --report-every-s 0 "$@"
    est=$!
}

ingest() {  # domain out extra…
    local dom=$1 o=$2; shift 2
    bg "$B/margbus-ingest" --domain "$dom" --wait-subscribers 3 --out "$o" \
        iio --accel bmi160 --gyro bmi160 --magn ak8975 \
        --hrtimer "imu@$IMU_HZ,magn@$MAG_HZ" --accel-trigger imu --magn-trigger magn "$@"
    ing=$!
}

step "run: $ROWS rows of $(basename "$TRIAL") at $IMU_HZ Hz, field at $MAG_HZ Hz"
R=$OUT/run
mkdir -p "$R"
snapshot > "$R/before.txt"
consumers kernel "$R"
bg "$B/margbus-i2c-feeder" feed --domain kernel --trial "$TRIAL" --from-s 20 --rows "$ROWS" --stall-ms 2000 --out "$R"
feeder=$!
ingest kernel "$R"
wait $feeder
sleep 0.5
stop $ing
stop $est
stop $logger
snapshot > "$R/after.txt"
step "run done"

# the real driver unbound mid-run and bound again: the estimator says its input is stale, the
# ingest (--reopen) waits for the device, sets it up again and marks a new stream
step "faults: unbind and bind the bmi160 driver"
F=$OUT/faults
mkdir -p "$F"
consumers kernel-f "$F" --input-timeout-ms 100
bg "$B/margbus-i2c-feeder" feed --domain kernel-f --trial "$TRIAL" --from-s 60 --rows 1600 \
    --stall-ms 20 --out "$F"
feeder=$!
ingest kernel-f "$F" --reopen
# 2 s of the stream first
for _ in $(seq 600); do
    [ "$(cat "$F/marg.csv" 2>/dev/null | wc -l)" -gt 400 ] && break
    sleep 0.1
done
step "unbind"
echo 0-0068 > /sys/bus/i2c/drivers/bmi160_i2c/unbind
sleep 1.5
step "bind"
echo 0-0068 > /sys/bus/i2c/drivers/bmi160_i2c/bind
wait $feeder
sleep 0.5
stop $ing
stop $est
stop $logger
"$B/margbus" iio list > "$F/iio-list-after.txt"
snapshot > "$F/after.txt"
step "faults done"
