#!/bin/bash
# Runs in the booted guest (tests/system/run.sh boot OUT DEB…), as root, under systemd, in
# this tree seen read-only: what an operator does with the packages, each step's evidence
# written to /out for the host's test (tests/tests/system.rs) to check.
#   install:  apt install ./margbus_*.deb ./margbus-network_*.deb
#   checks:   the user, systemd-analyze verify and security on every unit (the ingest also
#             with its IIO drop-in), man pages and bash completion
#   run:      systemctl start margbus.target and the network units, SYSTEM_SECONDS (20 s),
#             stop; the logger's rows and summaries, the journal, /dev/shm
#   purge:    apt purge; every file, the user, /run/margbus and /dev/shm as before install
set -uo pipefail
OUT=/out
SECONDS_RUN=${SYSTEM_SECONDS:-20}
# the simulator's rate: 2 kHz on a flight computer; this guest is emulated instruction by
# instruction (its logger lost samples at 500 Hz in a slow run, none at 1000 Hz in a fast one)
RATE_HZ=${SYSTEM_RATE_HZ:-200}
step() { echo "== $(cut -d' ' -f1 /proc/uptime) s: $*"; }
fail() { echo "guest: $*" >&2; exit 1; }
# every file of the root filesystem, but what apt, dpkg, systemd and the logs keep for
# themselves (their own records of the install, not the package's files)
files() {
    find / -xdev \( -path /var/lib/dpkg -o -path /var/lib/apt -o -path /var/cache \
        -o -path /var/log -o -path /var/lib/systemd -o -path /tmp -o -path /root \
        -o -path /etc/ld.so.cache \) -prune -o -print | sort
}

step "system: $(systemctl is-system-running 2>&1), $(uname -r), $(nproc) CPUs"
files > $OUT/files-before.txt
ls -A /dev/shm > $OUT/shm-before.txt

step "install: $*"
DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" \
    > $OUT/apt-install.txt 2>&1 || { cat $OUT/apt-install.txt; fail "apt install failed"; }
getent passwd margbus > $OUT/user.txt || fail "no margbus user after install"
ls -ld /run/margbus/iceoryx2 > $OUT/rundir.txt 2>&1 || fail "no /run/margbus/iceoryx2"

step "checks: systemd-analyze verify and security"
units=(margbus-ingest margbus-estimator margbus-logger margbus-controller margbus-bridge
       margbus-mavlink margbus-viz)
systemd-analyze verify margbus.target "${units[@]/%/.service}" > $OUT/verify.txt 2>&1
echo "rc=$?" >> $OUT/verify.txt
: > $OUT/security.txt
for u in "${units[@]}"; do
    systemd-analyze security --no-pager "$u.service" > $OUT/security-$u.txt 2>&1
    grep "Overall exposure level" $OUT/security-$u.txt >> $OUT/security.txt
done
# the ingest on a real IMU: the packaged drop-in in place
install -d /etc/systemd/system/margbus-ingest.service.d
cp /usr/share/doc/margbus/margbus-ingest-iio.conf.example /etc/systemd/system/margbus-ingest.service.d/iio.conf
systemctl daemon-reload
systemd-analyze security --no-pager margbus-ingest.service > $OUT/security-margbus-ingest-iio.txt 2>&1
sed 's/margbus-ingest.service/margbus-ingest.service (iio drop-in)/' \
    <(grep "Overall exposure level" $OUT/security-margbus-ingest-iio.txt) >> $OUT/security.txt
rm -r /etc/systemd/system/margbus-ingest.service.d
systemctl daemon-reload
cat $OUT/security.txt

step "checks: manual pages and completion"
man -P cat margbus 2>&1 | head -40 > $OUT/man-margbus.txt
man -P cat margbus-demo 2>&1 | head -40 > $OUT/man-margbus-demo.txt
man -P cat margbus-mavlink 2>&1 | head -40 > $OUT/man-margbus-mavlink.txt
bash -c '. /usr/share/bash-completion/bash_completion
         _completion_loader margbus
         COMP_WORDS=(margbus de); COMP_CWORD=1; COMP_LINE="margbus de"; COMP_POINT=10
         $(complete -p margbus | sed "s/.*-F \([^ ]*\) .*/\1/") margbus de margbus
         printf "%s\n" "${COMPREPLY[@]}"' > $OUT/completion.txt 2>&1

step "run: margbus.target and the network units, ${SECONDS_RUN} s at ${RATE_HZ} Hz"
# as an operator sets the rate: in the ingest's configuration (a conffile; purge removes it)
sed -i "s/^rate_hz = .*/rate_hz = $RATE_HZ/" /etc/margbus/ingest.toml
echo "{\"rate_hz\": $RATE_HZ, \"seconds\": $SECONDS_RUN}" > $OUT/settings.json
systemctl start margbus.target margbus-bridge.service margbus-mavlink.service margbus-viz.service
sleep "$SECONDS_RUN"
systemctl list-units --no-pager --all 'margbus*' > $OUT/units-running.txt
ls -lA /dev/shm > $OUT/shm-running.txt
ls -lA /run/margbus/iceoryx2 > $OUT/iceoryx2-running.txt 2>&1
# the live view answers on its port, the MAVLink bridge has been sending
(exec 3<>/dev/tcp/127.0.0.1/8765 && echo open) > $OUT/viz-port.txt 2>&1
for u in "${units[@]}"; do
    echo "$u $(systemctl show -P ActiveState "$u.service") $(systemctl show -P NRestarts "$u.service")"
done > $OUT/active.txt
cat $OUT/active.txt
step "stop"
# the target's stop returns once its own job is done; its parts stop beside it (the logger
# finishing its files, a Zenoh session closing): wait for each to be down
t0=$(cut -d' ' -f1 /proc/uptime)
systemctl stop margbus.target
for u in "${units[@]}"; do
    for i in $(seq 80); do
        case $(systemctl show -P ActiveState "$u.service") in
            active|deactivating|activating) sleep 0.5 ;;
            *) break ;;
        esac
        # still going after 8 s: where each of its threads is, for the log
        if [ "$i" = 16 ]; then
            pid=$(systemctl show -P MainPID "$u.service")
            for t in /proc/$pid/task/*; do
                echo "$u $pid $(cat $t/comm): $(cat $t/wchan) | $(cat $t/syscall 2>&1) | $(cut -d' ' -f3 $t/stat)"
            done >> $OUT/stuck.txt 2>&1
        fi
    done
    echo "$u down by $(awk -v t0="$t0" '{printf "%.1f", $1 - t0}' /proc/uptime) s"
done
for u in "${units[@]}"; do
    echo "$u $(systemctl show -P ActiveState "$u.service") $(systemctl show -P Result "$u.service") $(systemctl show -P ExecMainStatus "$u.service")"
done > $OUT/stopped.txt
cat $OUT/stopped.txt
journalctl --no-pager -o short-monotonic -u 'margbus*' > $OUT/journal.txt 2>&1
mkdir -p $OUT/state
cp -r /var/lib/margbus/. $OUT/state/ 2>/dev/null
ls -lA /dev/shm > $OUT/shm-stopped.txt

step "purge"
DEBIAN_FRONTEND=noninteractive apt-get purge -y margbus-network margbus > $OUT/apt-purge.txt 2>&1 \
    || { cat $OUT/apt-purge.txt; fail "apt purge failed"; }
systemctl daemon-reload
files > $OUT/files-after.txt
ls -A /dev/shm > $OUT/shm-after.txt
{ getent passwd margbus; getent group margbus; } > $OUT/user-after.txt
ls -d /run/margbus /tmp/iceoryx2 > $OUT/left-after.txt 2>/dev/null
step "done"
exit 0
