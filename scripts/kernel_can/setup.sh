#!/bin/sh
# The guest of make test-can, prepared once and cached outside the checkout (RIG_KERNEL_CAN_CACHE, default
# ~/.cache/rig-kernel-can): QEMU, a static busybox and can-utils from Debian's packages on the host; Debian's stock
# kernel package downloaded and unpacked there (never installed on the host: that would pull initramfs-tools, kmod
# and udev); the kernel extracted for QEMU to boot; an initramfs of busybox, the 9p and CAN modules and init.
# Each step is skipped when its result is already there; the initramfs is rebuilt when init changes.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
CACHE=${RIG_KERNEL_CAN_CACHE:-$HOME/.cache/rig-kernel-can}
mkdir -p "$CACHE/deb"
now() { date +%s.%N; }
took() { echo "$1 $(now)" | awk '{printf "%.1f", $2 - $1}'; }

t=$(now)
missing=""
command -v qemu-system-x86_64 >/dev/null || missing="$missing qemu-system-x86"
# the initramfs holds busybox alone: it must be the static one (ldd fails on a static binary)
if [ ! -x /bin/busybox ] || ldd /bin/busybox >/dev/null 2>&1; then missing="$missing busybox-static"; fi
command -v candump >/dev/null || missing="$missing can-utils"
if [ -n "$missing" ]; then
    [ "$(id -u)" = 0 ] || { echo "test-can: setup: needs root to install$missing"; exit 1; }
    log=$(mktemp)
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $missing >"$log" 2>&1 \
        || { cat "$log"; rm -f "$log"; exit 1; }
    rm -f "$log"
    echo "test-can: setup: installed$missing in $(took "$t") s"
fi

# Debian's kernel: the package linux-image-amd64 depends on (its modules hold can, can-raw, can-bcm, can-gw, vcan)
PKG=$(apt-cache depends linux-image-amd64 2>/dev/null | sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*-amd64\)$/\1/p' | head -1)
[ -n "$PKG" ] || { echo "test-can: setup: apt knows no linux-image-amd64 (apt-get update?)"; exit 1; }
if [ ! -s "$CACHE/$PKG.vmlinux" ]; then
    t=$(now)
    (cd "$CACHE/deb" && ls "$PKG"_*.deb >/dev/null 2>&1 || apt-get -o APT::Sandbox::User=root download "$PKG" >/dev/null)
    rm -rf "$CACHE/kroot"
    dpkg-deb -x "$CACHE"/deb/"$PKG"_*.deb "$CACHE/kroot"
    KVER=$(ls "$CACHE/kroot/lib/modules" | head -1)
    python3 "$HERE/kernel.py" vmlinux "$CACHE/kroot/boot/vmlinuz-$KVER" "$CACHE/$PKG.vmlinux.tmp"
    mv "$CACHE/$PKG.vmlinux.tmp" "$CACHE/$PKG.vmlinux"
    echo "test-can: setup: $PKG downloaded, unpacked and its kernel extracted in $(took "$t") s"
fi
KVER=$(ls "$CACHE/kroot/lib/modules" | head -1)

STAMP="$PKG $(cksum < "$HERE/init") $(cksum < "$HERE/kernel.py")"
if [ ! -s "$CACHE/initramfs.gz" ] || [ "$(cat "$CACHE/initramfs.stamp" 2>/dev/null)" != "$STAMP" ]; then
    t=$(now)
    W=$(mktemp -d)
    trap 'rm -rf "$W"' EXIT
    mkdir -p "$W/bin" "$W/sbin" "$W/etc" "$W/proc" "$W/sys" "$W/dev" "$W/host" "$W/lib/modules"
    cp /bin/busybox "$W/bin/busybox"
    MODDIR="$CACHE/kroot/lib/modules/$KVER"
    python3 "$HERE/kernel.py" modules "$MODDIR" virtio_pci 9pnet_virtio 9p can can_raw can_bcm can_gw vcan \
        > "$W/etc/modules.list"
    : > "$W/etc/modules.order"
    while read -r m; do
        ko="${m%.xz}"
        mkdir -p "$W/lib/modules/$(dirname "$ko")"
        case "$m" in
            *.xz) python3 -c 'import lzma, sys; sys.stdout.buffer.write(lzma.open(sys.argv[1]).read())' \
                      "$MODDIR/$m" > "$W/lib/modules/$ko" ;;
            *) cp "$MODDIR/$m" "$W/lib/modules/$ko" ;;
        esac
        echo "$ko" >> "$W/etc/modules.order"
    done < "$W/etc/modules.list"
    cp "$HERE/init" "$W/init"
    chmod 755 "$W/init"
    # the host has no cpio: busybox's writes the newc archive the kernel unpacks
    (cd "$W" && find . | /bin/busybox cpio -o -H newc -R 0:0 2>/dev/null) | gzip -1 > "$CACHE/initramfs.gz.tmp"
    mv "$CACHE/initramfs.gz.tmp" "$CACHE/initramfs.gz"
    echo "$STAMP" > "$CACHE/initramfs.stamp"
    echo "test-can: setup: initramfs ($(wc -l < "$W/etc/modules.order") modules, $(du -k "$CACHE/initramfs.gz" | cut -f1) kB) in $(took "$t") s"
fi
echo "$CACHE/$PKG.vmlinux" > "$CACHE/kernel.path"
echo "test-can: setup: $(qemu-system-x86_64 --version | head -1), kernel $KVER ($PKG), initramfs in $CACHE"
