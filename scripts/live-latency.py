#!/usr/bin/env python3
"""The 1 ms loop's wake-up latency without a live view, with one Foxglove client reading, and
with that client beside one that subscribes and never reads (BENCHMARKS.md, "Live view").

    scripts/live-latency.py [--duration 20] [--runs 2] [--bin target/release/ecc-controller]

Needs the `websockets` package (the test suite's venv has it: target/pyenv/bin/python); the
clients are the test suite's own (crates/ecc-py/tests/test_live_view.py).
"""
import argparse
import asyncio
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "crates" / "ecc-py" / "tests"))
from test_live_view import Received, reader, stalled, start  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", default="20")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "ecc-controller"))
    a = ap.parse_args()
    base = [a.bin, "--duration", a.duration, "--no-log", "--json"]

    def plain():
        r = subprocess.run(base, capture_output=True, text=True, check=True)
        return json.loads(r.stdout), None

    def live(n_stalled):
        p, port = start([*base, "--live", "127.0.0.1:0"])

        async def go():
            first = asyncio.create_task(reader(port))
            others = [asyncio.create_task(stalled(port, Received())) for _ in range(n_stalled)]
            await asyncio.to_thread(p.wait)
            for o in others:
                o.cancel()
            return await first

        got = asyncio.run(go())
        return json.loads(p.stdout.read()), len(got.messages)

    for _ in range(a.runs):
        for name, run in (("no live view", plain), ("live, 1 reading client", lambda: live(0)),
                          ("live, reading + stalled client", lambda: live(1))):
            v, n = run()
            w, per = v["wake"], v["period"]
            print(f"{name:32s} wake p50 {w['p50_us']:.0f} p99 {w['p99_us']:.0f} p99.9 {w['p999_us']:.0f} "
                  f"max {w['max_us']:.0f} us; period p99 {per['p99_us']:.0f} us; overruns {v['overruns']}; "
                  f"messages {n if n is not None else '-'}", flush=True)


if __name__ == "__main__":
    main()
