"""The live view (`ecc-controller --live`, `ecc-sim run --live`) with a WebSocket client this
project did not write: the `websockets` package, speaking the Foxglove SDK's subprotocol
(`foxglove.sdk.v1`, the successor of `foxglove.websocket.v1` with the same messages). It
receives `serverInfo` and the advertised channels, subscribes, and decodes `messageData` frames;
every message it gets is, byte for byte and at the same log time, a message of the MCAP log of
the same run (read with the official `mcap` reader), with the log's schemas, every channel
advertised once; and what happens seldom (heel strikes, steps, transitions) arrives whole, the
first of each channel included. Every message of the log is valid against its channel's JSON
Schema (`jsonschema`, with the logs' convention that `null` stands for an undefined number). A
second client that subscribes and never reads stalls neither the loop nor the first client."""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import subprocess
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader
from websockets.asyncio.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01


def start(cmd: list[str]) -> tuple[subprocess.Popen[str], int]:
    """Starts a program with `--live 127.0.0.1:0`; returns it and the port it announced."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stderr is not None
    line = p.stderr.readline()
    m = re.search(r"live view on ws://127\.0\.0\.1:(\d+)", line)
    if m is None:
        p.kill()
        pytest.fail(f"no live-view address in {line!r}: {p.communicate()}")
    return p, int(m.group(1))


class Received:
    def __init__(self) -> None:
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}
        self.messages: list[tuple[str, int, bytes]] = []


async def subscribe_all(ws: ClientConnection, got: Received, msg: str, subs: dict[int, str]) -> None:
    j = json.loads(msg)
    if j["op"] == "serverInfo":
        got.server_info = j
    elif j["op"] == "advertise":
        new = []
        for c in j["channels"]:
            got.channels[c["id"]] = c
            sid = len(subs) + 1
            subs[sid] = c["topic"]
            new.append({"id": sid, "channelId": c["id"]})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))


async def reader(port: int) -> Received:
    """Reads everything until the server closes the connection."""
    got, subs = Received(), dict[int, str]()
    async with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None) as ws:  # type: ignore[list-item]
        assert ws.subprotocol == SUBPROTOCOL
        try:
            async for msg in ws:
                if isinstance(msg, str):
                    await subscribe_all(ws, got, msg, subs)
                elif msg[0] == MESSAGE_DATA:
                    sid, log_time = struct.unpack_from("<IQ", msg, 1)
                    got.messages.append((subs[sid], log_time, bytes(msg[13:])))
        except Exception:  # the server's stop ends the stream
            pass
    return got


async def stalled(port: int, got: Received) -> None:
    """Subscribes to everything, then reads nothing until cancelled (its receive queue is one
    frame: the socket's buffers fill and the server must drop or disconnect, never wait)."""
    subs: dict[int, str] = {}
    async with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None, max_queue=1,  # type: ignore[list-item]
                       close_timeout=0.1) as ws:
        while len(subs) < 8:
            msg = await ws.recv()
            if isinstance(msg, str):
                await subscribe_all(ws, got, msg, subs)
        await asyncio.sleep(3600)


def nullable(schema: Any) -> Any:
    """`schema` with `null` allowed wherever a number, an integer or a string is: the logs write
    an undefined value (a NaN, no ZMP, no fault) as `null` and declare no type unions, which
    Foxglove's schema reader does not take."""
    if isinstance(schema, dict):
        s = {k: nullable(v) for k, v in schema.items()}
        if s.get("type") in ("number", "integer", "string"):
            return {"anyOf": [s, {"type": "null"}]}
        return s
    if isinstance(schema, list):
        return [nullable(v) for v in schema]
    return schema


def check_schemas(path: Path) -> None:
    """Every message of the log at `path` against its channel's JSON Schema."""
    checkers: dict[str, jsonschema.Draft202012Validator] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic not in checkers:
                assert schema is not None and schema.encoding == "jsonschema", channel.topic
                s = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(s)
                checkers[channel.topic] = jsonschema.Draft202012Validator(nullable(s))
            errors = list(checkers[channel.topic].iter_errors(json.loads(message.data)))
            assert not errors, (channel.topic, message.log_time, errors[0].message, list(errors[0].path))


def log_messages(path: Path) -> tuple[dict[tuple[str, int], list[bytes]], dict[str, tuple[str, str, bytes]]]:
    by_time: dict[tuple[str, int], list[bytes]] = {}
    schemas: dict[str, tuple[str, str, bytes]] = {}
    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        summary = r.get_summary()
        assert summary is not None
        for c in summary.channels.values():
            sc = summary.schemas[c.schema_id]
            schemas[c.topic] = (sc.name, sc.encoding, bytes(sc.data))
        for _, channel, message in r.iter_messages():
            by_time.setdefault((channel.topic, message.log_time), []).append(bytes(message.data))
    return by_time, schemas


def check_against_the_log(got: Received, log: Path) -> dict[str, int]:
    by_time, schemas = log_messages(log)
    check_schemas(log)
    assert got.server_info is not None and got.server_info["op"] == "serverInfo"
    # The advertised channels are the log's, each once: topic, JSON encoding, the same JSON Schema.
    topics = [c["topic"] for c in got.channels.values()]
    assert sorted(topics) == sorted(schemas), (topics, list(schemas))
    for c in got.channels.values():
        name, encoding, data = schemas[c["topic"]]
        assert c["encoding"] == "json" and c["schemaName"] == name and c["schemaEncoding"] == encoding == "jsonschema"
        assert json.loads(c["schema"]) == json.loads(data), c["topic"]
    counts: dict[str, int] = {}
    for topic, log_time, data in got.messages:
        assert data in by_time.get((topic, log_time), []), (topic, log_time, data[:80])
        counts[topic] = counts.get(topic, 0) + 1
    return counts


def check_whole(got: Received, log: Path, topics: tuple[str, ...]) -> None:
    """Every message of the log on `topics` up to the last message the client got is among the
    client's: those channels are served whole, their first message too (a channel declared
    after a client connected lost it, and could refuse the client's subscription)."""
    by_time, _ = log_messages(log)
    last_live = max(t for (_, t, _) in got.messages)
    live = {(topic, t) for (topic, t, _) in got.messages}
    want = sorted((topic, t) for (topic, t) in by_time if topic in topics and t <= last_live)
    assert want, (topics, last_live)
    missing = [m for m in want if m not in live]
    assert not missing, (missing, want)


def test_the_controller_serves_its_log_live_and_a_stalled_client_changes_nothing(
    ecc_controller_bin: Path, tmp_path: Path
) -> None:
    log = tmp_path / "walk.mcap"
    p, port = start([str(ecc_controller_bin), "--duration", "3", "--log", str(log), "--json",
                     "--live", "127.0.0.1:0"])

    silent = Received()

    async def both() -> tuple[Received, bool]:
        a = asyncio.create_task(reader(port))
        b = asyncio.create_task(stalled(port, silent))
        await asyncio.to_thread(p.wait)
        # The program ended while the silent client still held its connection.
        still_connected = not b.done()
        b.cancel()
        return await a, still_connected

    got, still_connected = asyncio.run(both())
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert json.loads(out)["stop"] == "duration reached"
    assert still_connected and len(silent.channels) >= 8
    counts = check_against_the_log(got, log)
    # The reader got the signals at about 100 Hz for the whole walk (decimated from 1 kHz)...
    for topic in ("/joint_state", "/torque", "/energy", "/contact", "/loop", "/motors"):
        assert counts.get(topic, 0) >= 150, counts
    assert counts.get("/walker", 0) >= 40 and counts.get("/hw_events", 0) >= 3, counts
    check_whole(got, log, ("/hw_events",))
    # ... until its end, beside the client that never read.
    by_time, _ = log_messages(log)
    last_log = max(t for (topic, t) in by_time if topic == "/joint_state")
    last_live = max(t for (topic, t, _) in got.messages if topic == "/joint_state")
    assert last_log - last_live < 100_000_000, (last_log, last_live)


def test_a_simulation_plays_live_and_bad_options_are_refused(ecc_sim_bin: Path, tmp_path: Path) -> None:
    log = tmp_path / "fig7.mcap"
    p, port = start([str(ecc_sim_bin), "run", "fig7", "--duration", "2", "--out", str(log),
                     "--live", "127.0.0.1:0", "--speed", "2", "-q"])
    got = asyncio.run(reader(port))
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    counts = check_against_the_log(got, log)
    assert counts.get("/joint_state", 0) >= 100 and counts.get("/steps", 0) >= 1, counts
    check_whole(got, log, ("/events", "/steps"))
    # Decimated by log time: at most one sample per 10 ms of the 2 s (from 1 kHz).
    assert counts["/joint_state"] <= 201, counts
    # The kneed biped's log plays the same way, its signals decimated too.
    klog = tmp_path / "fig12.mcap"
    p, port = start([str(ecc_sim_bin), "run", "fig12", "--duration", "2", "--out", str(klog),
                     "--live", "127.0.0.1:0", "--speed", "4", "-q"])
    got = asyncio.run(reader(port))
    assert p.wait(timeout=60) == 0
    counts = check_against_the_log(got, klog)
    assert 20 <= counts.get("/kneed/joint_state", 0) <= 201 and counts.get("/kneed/walker", 0) <= 61, counts
    check_whole(got, klog, ("/kneed/events", "/kneed/steps"))
    # Refused before anything runs or is written: a speed that is no speed, an address in use.
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        for args, needle in ((["--live", "127.0.0.1:0", "--speed", "0"], "--speed"),
                             (["--live", f"127.0.0.1:{busy}"], "--live"),
                             (["--live", "nowhere"], "--live")):
            r = subprocess.run([str(ecc_sim_bin), "run", "fig7", "--out", str(tmp_path / "x.mcap"), *args],
                               capture_output=True, text=True, timeout=60)
            assert r.returncode == 2 and needle in r.stderr, (args, r.stderr)
            assert not (tmp_path / "x.mcap").exists()
        r = subprocess.run([str(Path(ecc_sim_bin).parent / "ecc-controller"), "--no-log", "--live", f"127.0.0.1:{busy}"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "no motor was enabled" in r.stderr, r.stderr
