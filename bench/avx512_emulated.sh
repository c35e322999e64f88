#!/usr/bin/env bash
# Runs the fast engine's parity tests on the AVX-512 kernels in an emulated AVX-512 CPU, for
# machines that lack AVX-512 (the tests run every instruction set the machine has, so on an
# AVX-512 machine plain `cargo test` already covers them).
#
# The emulator is Bochs (Debian package `bochs`, CPU model corei7_skylake_x: AVX-512 F, CD, BW,
# DQ, VL) booting a Debian Linux 5.10 kernel (package linux-image-5.10.0-30-amd64 from bullseye:
# 6.x kernels reject Bochs 2.7's XSAVE sizes and turn AVX off; `noxsaves`, because Bochs's
# compacted XSAVES corrupts vector state across context switches) with an initramfs that holds
# busybox, the test binaries, their shared libraries and ../shared. Nothing is
# written into the repository; everything lives in a temporary directory (kept with --keep).
#
# Usage: bench/avx512_emulated.sh [--keep] [--timeout SECONDS]
# Needs root for apt-get (Debian/Ubuntu). Takes about 10 minutes plus the release build.
set -euo pipefail

keep=0
timeout_s=1500
while [[ $# -gt 0 ]]; do
  case "$1" in
    --keep) keep=1 ;;
    --timeout) timeout_s="$2"; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done

root="$(cd "$(dirname "$0")/.." && pwd)"
shared="$(cd "$root/.." && pwd)/shared"
[[ -d "$shared/snapshot/weights" ]] || { echo "needs $shared (official weights, golden outputs)" >&2; exit 2; }
work="$(mktemp -d -t crossloop-avx512.XXXXXX)"
[[ $keep == 1 ]] || trap 'rm -rf "$work"' EXIT
echo "work directory: $work"

echo "== tools (apt)"
export DEBIAN_FRONTEND=noninteractive
if ! command -v bochs >/dev/null || ! command -v xorriso >/dev/null || [[ ! -f /usr/lib/ISOLINUX/isolinux.bin ]] || [[ ! -f /bin/busybox ]]; then
  apt-get install -y -q bochs bochsbios vgabios isolinux syslinux-common xorriso busybox-static cpio >/dev/null
fi
apt_dir="$work/apt"
mkdir -p "$apt_dir/lists/partial" "$apt_dir/cache/archives/partial"
echo "deb [trusted=yes] http://deb.debian.org/debian bullseye main" >"$apt_dir/sources.list"
apt_opts=(-o "Dir::Etc::sourcelist=$apt_dir/sources.list" -o "Dir::Etc::sourceparts=-"
  -o "Dir::State::Lists=$apt_dir/lists" -o "Dir::Cache=$apt_dir/cache")
apt-get "${apt_opts[@]}" update -q >/dev/null
(cd "$work" && apt-get "${apt_opts[@]}" download -q linux-image-5.10.0-30-amd64 2>/dev/null)
dpkg-deb -x "$work"/linux-image-5.10.0-30-amd64_*.deb "$work/kernel"

echo "== test binaries (cargo test --release --no-run)"
bins=()
for target in "-p crossloop-predictor --lib" "-p crossloop --test tests"; do
  # shellcheck disable=SC2086
  while IFS= read -r b; do bins+=("$b"); done < <(
    cd "$root" && cargo test --release --no-run --message-format=json $target 2>/dev/null |
      python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["profile"]["test"]:
        print(m["executable"])')
done
[[ ${#bins[@]} -eq 2 ]] || { echo "expected 2 test binaries, got ${#bins[@]}" >&2; exit 1; }

echo "== initramfs"
fs="$work/rootfs"
mkdir -p "$fs"/{bin,dev,proc,sys,tmp,lib64,tests} "$fs$shared" "$fs$root/predictor"
cp /bin/busybox "$fs/bin/"
cp -r "$shared/." "$fs$shared/"
for b in "${bins[@]}"; do
  name="$(basename "$b" | sed 's/-[0-9a-f]*$//')"
  strip -o "$fs/tests/$name" "$b"
  ldd "$b" | awk '/=>/ {print $3} /ld-linux/ {print $1}' | while read -r lib; do
    [[ -f "$lib" ]] && cp -n --parents "$lib" "$fs/"
  done
done
cat >"$fs/init" <<EOF
#!/bin/busybox sh
/bin/busybox mount -t proc proc /proc
/bin/busybox mount -t sysfs sys /sys
/bin/busybox mount -t devtmpfs dev /dev
/bin/busybox mount -t tmpfs tmp /tmp
export PATH=/bin HOME=/tmp RUST_BACKTRACE=1 CROSSLOOP_REQUIRE_SHARED=1 CROSSLOOP_EXPECT_ISA=avx512
echo "EMU cpu flags: \$(/bin/busybox grep -m1 -o 'avx512[a-z]*' /proc/cpuinfo | /bin/busybox tr '\n' ' ')"
cd $root/predictor
/tests/crossloop_predictor --test-threads 1 fast; echo "EMU exit predictor: \$?"
cd $root
/tests/tests --test-threads 1 snapshot_model; echo "EMU exit tests: \$?"
/bin/busybox sync
/bin/busybox sleep 2
/bin/busybox poweroff -f
EOF
chmod +x "$fs/init"
mkdir -p "$work/iso/isolinux"
cp /usr/lib/ISOLINUX/isolinux.bin /usr/lib/syslinux/modules/bios/ldlinux.c32 "$work/iso/isolinux/"
cp "$work"/kernel/boot/vmlinuz-* "$work/iso/vmlinuz"
(cd "$fs" && find . | cpio -o -H newc 2>/dev/null | gzip -1 >"$work/iso/initrd.gz")
cat >"$work/iso/isolinux/isolinux.cfg" <<'EOF'
DEFAULT emu
PROMPT 0
TIMEOUT 0
LABEL emu
  KERNEL /vmlinuz
  APPEND initrd=/initrd.gz console=ttyS0,115200 loglevel=4 mitigations=off tsc=reliable nosmp noxsaves
EOF
xorriso -as mkisofs -quiet -o "$work/boot.iso" -b isolinux/isolinux.bin -c isolinux/boot.cat \
  -no-emul-boot -boot-load-size 4 -boot-info-table "$work/iso" 2>/dev/null

echo "== boot (Bochs, emulated AVX-512 CPU; output in $work/serial.txt)"
cat >"$work/bochsrc" <<EOF
megs: 2048
cpu: model=corei7_skylake_x, count=1, ips=200000000
romimage: file=/usr/share/bochs/BIOS-bochs-latest
vgaromimage: file=/usr/share/vgabios/vgabios.bin
display_library: rfb, options="timeout=0"
ata0-master: type=cdrom, path=$work/boot.iso, status=inserted
boot: cdrom
com1: enabled=1, mode=file, dev=$work/serial.txt
clock: sync=none, time0=local
log: $work/bochs.log
panic: action=fatal
error: action=ignore
info: action=ignore
debug: action=ignore
EOF
# Bochs is built with its debugger here: "c" starts the machine, "quit" ends it.
printf 'c\nquit\n' | timeout "$timeout_s" bochs -q -f "$work/bochsrc" >"$work/bochs.out" 2>&1 || true
grep -a -E "^EMU|^test |test result|panicked|FAILED|SKIPPED" "$work/serial.txt" || true
grep -a -q "avx512f" "$work/serial.txt" || { echo "the emulated CPU did not report AVX-512" >&2; exit 1; }
grep -a -q "the_expected_instruction_set_is_detected ... ok" "$work/serial.txt" &&
  grep -a -q "EMU exit predictor: 0" "$work/serial.txt" && grep -a -q "EMU exit tests: 0" "$work/serial.txt" ||
  { echo "AVX-512 parity tests failed or did not finish (see $work/serial.txt)" >&2; exit 1; }
echo "AVX-512 parity tests passed in the emulator"
