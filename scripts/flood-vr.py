#!/usr/bin/env python3
"""Floods the virtual robot's pty with valid traffic and reports its memory and Ctrl-C latency.

    scripts/flood-vr.py [--bus slcan|dynamixel] [--mb 30] [--queue N] [--bin target/release/ecc-virtual-robot]

SLCAN: the channel is opened (`O`), then `t00187FFF7FF0000007FF` lines (a valid MIT command to
motor 1) are written as fast as the pty takes them. DYNAMIXEL: PING packets to servo 1. The
client never reads its replies (the hostile case). Printed: RSS before, peak RSS (VmHWM) during
the flood, RSS 3 s after the writer stopped, how long SIGINT took to end the process, and the
robot's final summary (its queue counters).
"""
import argparse
import os
import signal
import subprocess
import sys
import termios
import time
import tty


def crc16(data: bytes) -> int:
    """DYNAMIXEL Protocol 2.0's CRC-16 (polynomial 0x8005, MSB first, initial 0)."""
    crc = 0
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def ping(servo_id: int) -> bytes:
    body = bytes([0xFF, 0xFF, 0xFD, 0x00, servo_id, 0x03, 0x00, 0x01])
    c = crc16(body)
    return body + bytes([c & 0xFF, c >> 8])


def rss_kb(pid: int, key: str = "VmRSS") -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bus", choices=["slcan", "dynamixel"], default="slcan")
    ap.add_argument("--mb", type=float, default=30.0)
    ap.add_argument("--bin", default="target/release/ecc-virtual-robot")
    ap.add_argument("--queue", type=int, help="the robot's output_queue (default: its own)")
    a = ap.parse_args()
    args = [a.bin, "--status-every", "0"]
    cfg = None
    if a.bus == "dynamixel" or a.queue:
        cfg = f"/tmp/flood-vr-{os.getpid()}.toml"
        with open(cfg, "w") as f:
            f.write(f'bus = "{a.bus}"\n')
            if a.queue:
                f.write(f"output_queue = {a.queue}\n")
        args += ["--config", cfg]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    path = p.stdout.readline().strip()
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    termios.tcflush(fd, termios.TCIOFLUSH)
    before = rss_kb(p.pid)
    if a.bus == "slcan":
        os.write(fd, b"O\r")
        unit = b"t00187FFF7FF0000007FF\r"
    else:
        unit = ping(1)
    chunk = unit * (65536 // len(unit))
    total = int(a.mb * 1e6)
    sent = 0
    peak = before
    t0 = time.monotonic()
    while sent < total:
        sent += os.write(fd, chunk)
        peak = max(peak, rss_kb(p.pid))
    flood_s = time.monotonic() - t0
    after = []
    for _ in range(6):
        time.sleep(0.5)
        after.append(rss_kb(p.pid))
    hwm = rss_kb(p.pid, "VmHWM")
    t1 = time.monotonic()
    p.send_signal(signal.SIGINT)
    try:
        out, _ = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        out, _ = p.communicate()
    exit_s = time.monotonic() - t1
    os.close(fd)
    if cfg:
        os.remove(cfg)
    print(f"bus {a.bus}: {sent / 1e6:.1f} MB in {flood_s:.1f} s ({sent / 1e6 / flood_s:.1f} MB/s)")
    print(f"RSS before {before / 1024:.1f} MB, peak (VmHWM) {hwm / 1024:.1f} MB, "
          f"after the writer stopped {after[0] / 1024:.1f} -> {after[-1] / 1024:.1f} MB (3 s)")
    print(f"SIGINT to exit: {exit_s * 1e3:.0f} ms, exit status {p.returncode}")
    print(out.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
