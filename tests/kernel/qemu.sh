# Sourced by tests/kernel/run.sh and tests/system/run.sh: one qemu-system-x86_64 guest under
# pure emulation (-cpu max, 2 vCPUs, 2 GiB), the host's / read-only over 9p as `host` and OUT
# writable as `out`, the serial console in OUT/console.log (on stdio the guest ran twice as
# slowly under cargo test). qemu ends with the calling script, whatever ends it, and after
# TIMEOUT seconds at most; the guest writes OUT/guest.rc, which becomes the return code.
#
#   need NAME PACKAGE…                                    # apt-installs those not installed
#   guest_out NAME OUT                                    # makes OUT ready, prints its full path
#   guest NAME OUT TIMEOUT KERNEL INITRD APPEND [QEMU_ARGS…]
need() {
    local name=$1 p missing=()
    shift
    for p in "$@"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" \
            || missing+=("$p")
    done
    ((${#missing[@]})) || return 0
    echo "$name: installing ${missing[*]}" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null \
        || { apt-get update -qq
             DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null; }
}

guest_out() {
    local name=$1 out=$2
    mkdir -p "$out"
    out=$(cd "$out" && pwd)
    case "$out/" in
        /tmp/*|/run/*|/dev/*|/proc/*|/sys/*)
            echo "$name: OUT ($out) must not be under /tmp, /run, /dev, /proc or /sys: the guest has its own" >&2
            return 2 ;;
    esac
    rm -f "$out/guest.rc" "$out/guest.log" "$out/console.log"
    echo "$out"
}

guest() {
    local name=$1 out=$2 timeout=$3 kernel=$4 initrd=$5 append=$6 qemu
    shift 6
    timeout --kill-after=10 "$timeout" qemu-system-x86_64 \
        -machine q35 -cpu max -smp 2 -m 2048 -no-reboot -nodefaults \
        -display none -monitor none -serial "file:$out/console.log" \
        -kernel "$kernel" -initrd "$initrd" -append "$append" \
        -virtfs local,path=/,mount_tag=host,security_model=none,readonly=on,multidevs=remap \
        -virtfs local,path="$out",mount_tag=out,security_model=none,multidevs=remap \
        "$@" < /dev/null > "$out/qemu.log" 2>&1 &
    qemu=$!
    trap 'kill -TERM $qemu 2>/dev/null || true' EXIT
    trap 'exit 130' INT TERM
    wait $qemu || true
    trap - EXIT
    if [ ! -f "$out/guest.rc" ]; then
        echo "$name: the guest ended without a result; the console:" >&2
        tail -40 "$out/console.log" >&2
        return 1
    fi
    return "$(cat "$out/guest.rc")"
}
