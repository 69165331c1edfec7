"""Run the atheris fuzz targets for a bounded time (``DYNID_FUZZ_SECONDS`` per target, default 3).

`make test` runs them briefly; `make fuzz` sets ``DYNID_FUZZ_SECONDS`` (60 by default). Each
target runs in its own process (libFuzzer exits the process when it is done) from a seed corpus
made here: small valid MCAP files (chunked, unchunked, zstd, lz4, ros2idl schema) and the
shipped URDFs. A crash, a per-input timeout or a memory blow-up fails the test and shows the
offending input; libFuzzer's final statistics are printed either way.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.corpus import make_corpus

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
SECONDS = max(1, round(float(os.environ.get("DYNID_FUZZ_SECONDS", "3"))))


def _mcap_seeds(folder: Path) -> None:
    from dynid.pipeline.logs.log import Log
    from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap

    mc = make_corpus()
    msgs, stamps, q = mc.arm_messages(12)
    topic = mc.Topic("/joint_states")
    (folder / "chunked.mcap").write_bytes(mc.mcap_bytes(msgs, [topic], chunk_size=512))
    (folder / "unchunked.mcap").write_bytes(mc.mcap_bytes(msgs, [topic], chunked=False))
    idl = mc.Topic("/joint_states", encoding="ros2idl", text=mc.JOINTSTATE_IDL)
    (folder / "ros2idl.mcap").write_bytes(mc.mcap_bytes(msgs[:4], [idl]))
    log = Log(t_ns=stamps, joint_names=mc.JOINTS, position=q, velocity=2 * q, effort=np.cos(q))
    for compression in ("zstd", "lz4"):
        write_jointstate_mcap(folder / f"{compression}.mcap", log, compression=compression)


def _urdf_seeds(folder: Path) -> None:
    mc = make_corpus()
    for path in sorted((REPO / "sample_data" / "robots").glob("*.urdf")):
        (folder / path.name).write_bytes(path.read_bytes())
    (folder / "two_link.urdf").write_text(mc.urdf(mc.TWO_JOINTS, mc.TWO_LINKS), encoding="utf-8")


TARGETS = {"mcap": (_mcap_seeds, []), "urdf": (_urdf_seeds, [f"-dict={HERE / 'urdf.dict'}"])}


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_fuzz_target(target: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip(
        "atheris",
        reason="atheris is not installed (no wheels for this platform, e.g. macOS or aarch64): "
        "fuzzing skipped",
    )
    make_seeds, extra = TARGETS[target]
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    make_seeds(corpus)
    artifacts = tmp_path / "artifacts"
    artifacts.mkdir()
    cmd = [
        sys.executable,
        str(HERE / f"fuzz_{target}.py"),
        f"-max_total_time={SECONDS}",
        "-seed=1",
        "-timeout=30",  # one input taking longer is a finding (e.g. a quadratic path)
        "-rss_limit_mb=2048",  # so is memory growth (e.g. entity expansion)
        "-print_final_stats=1",
        f"-artifact_prefix={artifacts}/",
        *extra,
        str(corpus),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=SECONDS + 180, cwd=tmp_path)
    log = proc.stderr
    runs = re.search(r"Done (\d+) runs in (\d+) second", log)
    cov = re.findall(r"cov: (\d+)", log)
    n_runs, n_seconds = runs.groups() if runs else ("?", "?")
    with capsys.disabled():
        print(f"\nfuzz {target}: {n_runs} inputs in {n_seconds} s, coverage {cov[-1] if cov else '?'} edges")
    found = sorted(artifacts.iterdir())
    if proc.returncode != 0 or found:
        shown = [f"{p.name}: {p.read_bytes()[:400]!r}" for p in found]
        tail = "\n".join(log.splitlines()[-40:])
        pytest.fail(f"fuzz_{target} found a defect\n{tail}\ninputs:\n" + "\n".join(shown))
