"""The Foxglove layout in `docs/foxglove/ecc-walker.json` against real logs: a log of the release
`ecc-controller` on the virtual robot and one of `ecc-sim run`, read with the official `mcap`
reader. Every panel of the layout's tree is configured and every configured panel is in the
tree; every message path of its plots names a topic of the controller's log and resolves to a
number in its messages; the 3D panel's topic is a `foxglove.SceneUpdate` and the frame it follows
is published on `/tf`. The simulator's log has every path but the hardware's own channels."""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[3]
LAYOUT = REPO / "docs" / "foxglove" / "ecc-walker.json"
# Channels only the hardware loop writes (ecc-hw's hwlog): empty in a simulator's log.
HARDWARE_TOPICS = {"/reference", "/motors", "/loop", "/virtual_robot"}
PATH = re.compile(r"^(/[a-z_]+)((?:\.[A-Za-z_]+(?:\[\d+\])?)+)$")


def layout() -> dict[str, Any]:
    return json.loads(LAYOUT.read_text())


def leaves(node: Any) -> Iterator[str]:
    """The panel ids of a layout's mosaic tree."""
    if isinstance(node, str):
        yield node
    else:
        assert set(node) <= {"direction", "first", "second", "splitPercentage"}, node
        assert node["direction"] in ("row", "column"), node
        yield from leaves(node["first"])
        yield from leaves(node["second"])


def resolve(msg: Any, fields: str) -> Any:
    """`.a.b[1]` of a decoded JSON message."""
    for name, idx in re.findall(r"\.([A-Za-z_]+)(?:\[(\d+)\])?", fields):
        msg = msg[name]
        if idx:
            msg = msg[int(idx)]
    return msg


def messages(log: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    with open(log, "rb") as f:
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            out.setdefault(channel.topic, []).append((schema.name if schema else None, json.loads(message.data)))
    return out


def plot_paths() -> list[str]:
    return [p["value"] for k, c in layout()["configById"].items() if k.startswith("Plot!") for p in c["paths"]]


def test_the_tree_and_the_panels_agree() -> None:
    lay = layout()
    ids = list(leaves(lay["layout"]))
    assert len(ids) == len(set(ids)) and set(ids) == set(lay["configById"]), ids
    assert {i.split("!")[0] for i in ids} == {"3D", "Plot"}
    for p in plot_paths():
        assert PATH.match(p), p


@pytest.fixture(scope="module")
def controller_log(ecc_controller_bin: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Any]]:
    log = tmp_path_factory.mktemp("layout") / "walk.mcap"
    subprocess.run([str(ecc_controller_bin), "--duration", "2", "--log", str(log)],
                   check=True, capture_output=True, timeout=120)
    return messages(log)


def check_paths(log: dict[str, list[Any]], skip: set[str]) -> None:
    for p in plot_paths():
        m = PATH.match(p)
        assert m is not None, p
        topic, fields = m.groups()
        if topic in skip:
            assert topic not in log, topic
            continue
        assert topic in log, f"{p}: no {topic} in the log ({sorted(log)})"
        values = [resolve(msg, fields) for _, msg in log[topic]]
        # Numbers (the ZMP is null where R_n <= 0: a gap in the plot, not a wrong path).
        assert all(v is None or isinstance(v, (int, float)) for v in values), p
        assert sum(1 for v in values if v is not None and math.isfinite(v)) > len(values) // 2, p
    three_d = layout()["configById"]["3D!walker"]
    for topic, cfg in three_d["topics"].items():
        assert cfg["visible"] and topic in log, topic
        assert {s for s, _ in log[topic]} == {"foxglove.SceneUpdate"}, topic
    children = {msg["child_frame_id"] for _, msg in log["/tf"]}
    assert three_d["followTf"] in children, children


def test_every_path_resolves_in_a_controller_log(controller_log: dict[str, list[Any]]) -> None:
    check_paths(controller_log, skip=set())


def test_every_path_but_the_hardwares_resolves_in_a_simulator_log(run_cli: Callable[..., Path]) -> None:
    d = run_cli("run", "fig7", "--duration", "2", "--out", "fig7.mcap")
    check_paths(messages(d / "fig7.mcap"), skip=HARDWARE_TOPICS)
