"""Untrusted inputs are never unpickled, evaluated or entity-expanded.

dynid reads robot files, logs and stage files it did not write. Each test below would fail if the
reader were unsafe: the entity bomb is measured in memory (tracemalloc in-process, peak RSS of a
real CLI process), and a control run of the stdlib parser shows the measurement sees expansion;
the external entities point at a canary file and a listening socket; the pickled .npz carries a
payload that creates a file when unpickled, and a control load with allow_pickle=True shows it
would.
"""

from __future__ import annotations

import contextlib
import re
import resource
import socket
import subprocess
import sys
import tracemalloc
import xml.etree.ElementTree as StdET
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.load import load_robot

REPO = Path(__file__).resolve().parent.parent
ROBOT = REPO / "sample_data" / "robots" / "planar_2r.toml"
CASES = REPO / "tests" / "corpus" / "cases"
SOURCES = [REPO / d for d in ("cli", "pipeline", "trajectories")]

MEMORY_BOUND = 8 * 2**20
"""Peak Python allocation allowed for refusing a malicious URDF: far below one expansion level."""

LINKS = (
    '<link name="base"/><link name="l1"><inertial><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
)


def bomb(levels: int) -> str:
    """Billion laughs with `levels` levels of tenfold expansion: 3·10**levels characters expanded."""
    entities = "".join(f'<!ENTITY l{k} "{f"&l{k - 1};" * 10}">\n' for k in range(1, levels + 1))
    return (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [\n<!ENTITY l0 "lol">\n{entities}]>\n'
        f'<robot name="&l{levels};">{LINKS}'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>\n'
    )


def peak_allocation(fn) -> int:
    tracemalloc.start()
    with contextlib.suppress(Exception):  # the outcome is checked by the caller; here only memory matters
        fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def test_entity_bomb_is_refused_with_bounded_memory(tmp_path: Path) -> None:
    path = tmp_path / "bomb.urdf"
    path.write_text(bomb(9), encoding="utf-8")  # 3 GB if expanded
    with pytest.raises(RobotFileError, match=r"DTD|entit"):
        load_robot(path)
    assert peak_allocation(lambda: load_robot(path)) < MEMORY_BOUND


def test_the_memory_measurement_sees_an_expansion(tmp_path: Path) -> None:
    """Control: the stdlib parser expands a 6-level bomb (3 MB of text), and tracemalloc shows it."""
    text = bomb(6)
    root = StdET.fromstring(text)
    assert len(root.get("name")) == 3 * 10**6
    assert peak_allocation(lambda: StdET.fromstring(text)) > 3 * 10**6


def test_entity_bomb_through_the_cli_has_bounded_rss(tmp_path: Path) -> None:
    """A real `dynid` process refusing the bomb stays within a few MB of its own baseline RSS."""
    path = tmp_path / "bomb.urdf"
    path.write_text(bomb(9), encoding="utf-8")
    probe = (
        "import resource, sys\n"
        "from click.testing import CliRunner\n"
        "from dynid.cli.main import cli\n"
        "# warm-up on a small bad URDF, so every import is done before the baseline\n"
        "CliRunner().invoke(cli, ['trajectory', sys.argv[3], '-o', sys.argv[2]])\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "r = CliRunner().invoke(cli, ['trajectory', sys.argv[1], '-o', sys.argv[2]])\n"
        "after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print(r.exit_code, after - before)\n"
        "print(r.stderr)\n"
    )

    def limit_memory() -> None:  # an expansion would die here instead of swapping the machine
        resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))

    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            probe,
            str(path),
            str(tmp_path / "traj.csv"),
            str(CASES / "urdf_malformed.urdf"),
        ],
        capture_output=True,
        text=True,
        preexec_fn=limit_memory,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    code, grown_kb = proc.stdout.split("\n", 1)[0].split()
    assert code == "1", proc.stdout
    assert int(grown_kb) * 1024 < MEMORY_BOUND, f"RSS grew by {grown_kb} kB while refusing the bomb"
    assert "bomb.urdf" in proc.stdout
    assert not (tmp_path / "traj.csv").exists()


def test_external_entity_is_not_read(tmp_path: Path) -> None:
    canary = tmp_path / "secret.txt"
    canary.write_text("CANARY-7f3a", encoding="utf-8")
    path = tmp_path / "xxe.urdf"
    path.write_text(
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY xxe SYSTEM "file://{canary}">]>\n'
        f'<robot name="&xxe;">{LINKS}<joint name="&xxe;" type="revolute"><parent link="base"/>'
        '<child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/>'
        "</joint></robot>\n",
        encoding="utf-8",
    )
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    assert "CANARY" not in str(info.value)
    result = CliRunner().invoke(
        cli, ["ingest", str(path), str(CASES / "good_log.csv"), "-o", str(tmp_path / "o.csv")]
    )
    assert result.exit_code == 1
    assert "CANARY" not in result.output
    assert not (tmp_path / "o.csv").exists()
    assert peak_allocation(lambda: load_robot(path)) < MEMORY_BOUND


def test_external_dtd_is_not_fetched(tmp_path: Path) -> None:
    """A parameter entity pointing at a listening socket: the loader never connects."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.setblocking(False)
    port = server.getsockname()[1]
    path = tmp_path / "oob.urdf"
    path.write_text(
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY % ext SYSTEM "http://127.0.0.1:{port}/x.dtd">'
        " %ext;]>\n"
        f'<robot name="r">{LINKS}</robot>\n',
        encoding="utf-8",
    )
    try:
        with pytest.raises(RobotFileError):
            load_robot(path)
        # load_robot is synchronous: a fetch would already be waiting in the backlog.
        with pytest.raises(BlockingIOError):
            server.accept()
    finally:
        server.close()


class _Payload:
    """Unpickling this creates `path`: proof that a pickle was executed."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture(scope="module")
def real_stack(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("stack")
    runner = CliRunner()
    r = runner.invoke(
        cli, ["differentiate", str(ROBOT), str(CASES / "good_log.csv"), "-o", str(d / "states.csv")]
    )
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(cli, ["regressor", str(ROBOT), str(d / "states.csv"), "-o", str(d / "reg.npz")])
    assert r.exit_code == 0, r.stderr
    return d / "reg.npz"


def _poisoned(stack: Path, out: Path, canary: Path, key: str) -> Path:
    with np.load(stack, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    assert key in arrays
    payload = np.empty(1, dtype=object)
    payload[0] = _Payload(canary)
    arrays[key] = payload
    np.savez(out, **arrays)
    return out


@pytest.mark.parametrize("key", ["r_factors", "header"])
def test_pickled_npz_is_refused_not_unpickled(key: str, real_stack: Path, tmp_path: Path) -> None:
    canary = tmp_path / "unpickled.txt"
    npz = _poisoned(real_stack, tmp_path / "reg.npz", canary, key)
    result = CliRunner().invoke(cli, ["solve", str(npz), "-o", str(tmp_path / "model.json")])
    assert result.exit_code == 1, result.output
    assert result.stderr.startswith(f"Error: {npz}")
    assert not canary.exists(), "solve unpickled an untrusted .npz"
    assert not (tmp_path / "model.json").exists()
    # Control: the file really is an exploit (a pickle-enabled load runs the payload).
    with np.load(npz, allow_pickle=True) as data:
        data[key]
    assert canary.exists()


FORBIDDEN = {
    r"\bimport\s+pickle\b|\bpickle\.": "pickle",
    r"\bmarshal\.|\bshelve\.": "marshal/shelve",
    r"(?<![\w.])(?<!def )eval\s*\(|(?<![\w.])exec\s*\(": "eval/exec",
    r"allow_pickle\s*=\s*True": "allow_pickle=True",
    r"yaml\.(load|unsafe_load|full_load)\s*\(": "unsafe YAML load",
    r"\bET\.(parse|fromstring|iterparse|XML|XMLParser)\s*\(|minidom|\blxml\b": "a non-defused XML parser",
    r"shell\s*=\s*True|os\.system\s*\(|os\.popen\s*\(": "a shell",
}


def test_no_unsafe_deserialization_in_the_sources() -> None:
    """Static guard: the package never unpickles, evaluates, or parses XML without defusedxml."""
    found = []
    for folder in SOURCES:
        for path in sorted(folder.rglob("*.py")):
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                code = line.split("#", 1)[0]
                for pattern, what in FORBIDDEN.items():
                    if re.search(pattern, code):
                        found.append(f"{path.relative_to(REPO)}:{n}: {what}: {line.strip()}")
                if (
                    re.search(r"\bnp\.load\s*\(|\bnumpy\.load\s*\(", code)
                    and "allow_pickle=False" not in code
                ):
                    found.append(f"{path.relative_to(REPO)}:{n}: np.load without allow_pickle=False")
    assert not found, "\n".join(found)
