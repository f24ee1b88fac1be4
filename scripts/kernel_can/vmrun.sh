#!/bin/sh
# usage: vmrun.sh SCRIPT [TIMEOUT_S]
# Boot the test guest (setup.sh first) and run the host script SCRIPT in it as root, the host's / as its root; exit
# with SCRIPT's status (125 when none came back: the guest crashed or timed out). QEMU emulates the CPU (TCG): the
# /dev/kvm of these machines is a paravirtual one that cannot run a stock kernel (it dies on one emulation failure
# after another). One guest at a time, at low priority: the machine is shared.
set -u
SCRIPT=$(readlink -f "$1")
TIMEOUT_S=${2:-900}
CACHE=${RIG_KERNEL_CAN_CACHE:-$HOME/.cache/rig-kernel-can}
KERNEL=$(cat "$CACHE/kernel.path")
RCFILE=$(mktemp "${TMPDIR:-/tmp}/rig-guest-rc.XXXXXX")
# -cpu max: every feature TCG can emulate; multidevs=remap: the host's / spans several file systems (inode numbers
# would clash over 9p); the console is the serial port on stdio, nothing else is attached. no_timer_check: on a
# loaded host the emulated CPU is too slow for the kernel's IO-APIC timer check, which then panics at boot
# ("IO-APIC + timer doesn't work!", seen with both cores busy); the timer works, only the check's timing fails
nice -n 10 timeout --foreground -k 10 "$TIMEOUT_S" qemu-system-x86_64 \
    -accel tcg,thread=multi -cpu max -m "${RIG_GUEST_MEM_MB:-2048}" -smp "${RIG_GUEST_CPUS:-2}" \
    -nographic -no-reboot -nodefaults -serial stdio -monitor none \
    -kernel "$KERNEL" -initrd "$CACHE/initramfs.gz" \
    -append "console=ttyS0 quiet panic=-1 no_timer_check rig.script=$SCRIPT rig.rc=$RCFILE rig.cache=loose" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=passthrough,multidevs=remap,id=hostroot
q=$?
status=$(cat "$RCFILE" 2>/dev/null)
rm -f "$RCFILE"
if [ -z "$status" ]; then
    echo "test-can: no exit status came back from the guest (qemu or its timeout ended with $q)" >&2
    exit 125
fi
exit "$status"
