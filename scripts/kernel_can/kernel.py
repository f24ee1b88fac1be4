#!/usr/bin/env python3
"""What the guest needs from an unpacked Debian kernel package, without its tools (no depmod, no kmod, no cpio):

kernel.py vmlinux VMLINUZ OUT        the ELF kernel inside Debian's compressed bzImage, which QEMU boots directly
                                     (-kernel with a PVH note); a plain bzImage would boot too, this is faster
kernel.py modules MODDIR NAME...     the module files NAME needs, dependencies first, one path per line
                                     (relative to MODDIR), read from each module's .modinfo "depends=" field
"""

from __future__ import annotations

import lzma
import os
import struct
import sys


def vmlinux(src: str, out: str) -> None:
    data = open(src, "rb").read()
    at = data.find(b"\xfd7zXZ\x00")  # Debian compresses the kernel with xz
    if at < 0:
        sys.exit(f"kernel.py: {src}: no xz stream in it (not a Debian bzImage?)")
    elf = lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(data[at:])
    if elf[:4] != b"\x7fELF":
        sys.exit(f"kernel.py: {src}: the xz stream is not an ELF kernel")
    with open(out, "wb") as f:
        f.write(elf)


def _module_bytes(path: str) -> bytes:
    data = open(path, "rb").read()
    return lzma.decompress(data) if path.endswith(".xz") else data


def _depends(path: str) -> list[str]:
    """The ``depends=`` names in an ELF64 module's .modinfo section."""
    d = _module_bytes(path)
    if d[:4] != b"\x7fELF" or d[4] != 2:
        sys.exit(f"kernel.py: {path}: not an ELF64 module")
    shoff = struct.unpack_from("<Q", d, 0x28)[0]
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", d, 0x3A)
    sections = [struct.unpack_from("<IIQQQQ", d, shoff + i * shentsize) for i in range(shnum)]
    names_at = sections[shstrndx][4]
    for name_off, _type, _flags, _addr, off, size in sections:
        name = d[names_at + name_off : d.index(b"\0", names_at + name_off)]
        if name == b".modinfo":
            for field in d[off : off + size].split(b"\0"):
                if field.startswith(b"depends="):
                    return [m for m in field[8:].decode().split(",") if m]
    return []


def modules(moddir: str, wanted: list[str]) -> list[str]:
    files = {}
    for root, _dirs, names in os.walk(moddir):
        for n in names:
            if n.endswith((".ko", ".ko.xz")):
                key = n.split(".ko")[0].replace("-", "_")
                files[key] = os.path.relpath(os.path.join(root, n), moddir)
    order: list[str] = []
    seen: set[str] = set()

    def visit(name: str) -> None:
        key = name.replace("-", "_")
        if key in seen:
            return
        seen.add(key)
        if key not in files:  # built into this kernel
            return
        for dep in _depends(os.path.join(moddir, files[key])):
            visit(dep)
        order.append(files[key])

    for name in wanted:
        visit(name)
    return order


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "vmlinux":
        vmlinux(sys.argv[2], sys.argv[3])
    elif len(sys.argv) >= 4 and sys.argv[1] == "modules":
        print("\n".join(modules(sys.argv[2], sys.argv[3:])))
    else:
        sys.exit(__doc__)
