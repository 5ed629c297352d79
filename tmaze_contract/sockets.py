"""The addresses a process's sockets are bound to, read from /proc/net (Linux): what a DDS
participant actually listens on, whatever its profile or discovery range claims."""

from __future__ import annotations

import ipaddress
import os
import socket
import struct
from pathlib import Path


def bound_addresses(pid: int | None = None) -> list[tuple[str, str, int]]:
    """(protocol, local address, port) of every IPv4/IPv6 UDP and TCP socket of a process (this
    one by default); empty where /proc cannot be read."""
    pid = os.getpid() if pid is None else pid
    inodes = set()
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return []
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for proto in ("udp", "udp6", "tcp", "tcp6"):
        table = Path(f"/proc/{pid}/net/{proto}")
        if not table.exists():
            continue
        for line in table.read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            address, port = fields[1].split(":")
            raw = bytes.fromhex(address)
            if len(raw) == 4:
                ip = socket.inet_ntop(socket.AF_INET, struct.pack("<I", int(address, 16)))
            else:  # four little-endian 32-bit words
                words = struct.unpack("<4I", raw)
                ip = socket.inet_ntop(socket.AF_INET6, struct.pack(">4I", *words))
            found.append((proto, ip, int(port, 16)))
    return found


def beyond_loopback(addresses: list[tuple[str, str, int]]) -> list[tuple[str, str, int]]:
    """Those bound to an address other than 127.0.0.0/8 or ::1 (0.0.0.0 included: every
    interface)."""
    return [a for a in addresses if not ipaddress.ip_address(a[1]).is_loopback]
