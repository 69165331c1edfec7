"""Every case of the bad-input corpus (tests/corpus/cases.toml) through the real CLI.

For a bad input dynid must exit 1 (or the documented code), print one clear ``Error:`` line on
stderr naming the file and the problem, never a traceback, and leave no output file behind. The
few awkward-but-valid files (unchunked MCAP, ros2idl schema, ...) must be read, and the
positions read must be the ones written.
"""

from __future__ import annotations

import tomllib
import traceback
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from helpers.corpus import make_corpus

HERE = Path(__file__).resolve().parent
CORPUS = HERE / "corpus"
CASES_DIR = CORPUS / "cases"
REPO = HERE.parent
ROBOTS = REPO / "sample_data" / "robots"
CASES: list[dict] = tomllib.loads((CORPUS / "cases.toml").read_text(encoding="utf-8"))["case"]

# Cases that fail because of a defect in code this suite does not own: each is reported to the
# lead with the command, the input, what was expected and what happened. strict=True makes the
# test fail as soon as the defect is fixed, so the entry gets removed.
KNOWN_BUGS: dict[str, str] = {}

MAX_ERROR_LINE = 400
"""A "single clear line": longer than this is a dump, not a message."""


def run_cli(args: list[str]):
    """Invoke dynid in-process; a Python exception escaping the CLI is reported as a failure, and so is
    a Python warning (in a real process it would print two more lines of noise on the user's stderr)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = CliRunner().invoke(cli, args, catch_exceptions=True)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        tb = "".join(traceback.format_exception(*result.exc_info))
        pytest.fail(f"dynid {' '.join(args)} raised (a traceback for the user):\n{tb}")
    # ResourceWarnings are emitted by the garbage collector at random later moments (numpy's np.load
    # leaks its file when the zip is bad): not attributable to the case being run.
    quiet = DeprecationWarning | PendingDeprecationWarning | ResourceWarning
    noise = [w for w in caught if not issubclass(w.category, quiet)]
    if noise:
        shown = "; ".join(
            f"{w.category.__name__}: {w.message} ({Path(w.filename).name}:{w.lineno})" for w in noise
        )
        pytest.fail(f"dynid {' '.join(args)} printed Python warnings: {shown}")
    return result


class GoodFiles:
    """Valid stage files made from cases/good_log.csv by the real pipeline, built on first use."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._made: dict[str, Path] = {}

    def _run(self, args: list[str]) -> None:
        result = run_cli(args)
        assert result.exit_code == 0, f"dynid {' '.join(args)} failed:\n{result.stderr}"

    def get(self, name: str) -> Path:
        if name in self._made:
            return self._made[name]
        robot = str(ROBOTS / "planar_2r.toml")
        f = self.folder
        if name == "good_model":
            self._run(["identify", robot, str(CASES_DIR / "good_log.csv"), "-o", str(f / "run")])
            path = f / "run" / "model.json"
        elif name == "good_states":
            self._run(
                [
                    "differentiate",
                    str(ROBOTS / "planar_2r.toml"),
                    str(CASES_DIR / "good_log.csv"),
                    "-o",
                    str(f / "states.csv"),
                ]
            )
            path = f / "states.csv"
        elif name == "good_stack":
            self._run(["regressor", robot, str(self.get("good_states")), "-o", str(f / "reg.npz")])
            path = f / "reg.npz"
        else:
            raise KeyError(name)
        self._made[name] = path
        return path


@pytest.fixture(scope="module")
def good_files(tmp_path_factory: pytest.TempPathFactory) -> GoodFiles:
    return GoodFiles(tmp_path_factory.mktemp("good"))


@pytest.fixture(scope="module")
def truth_positions() -> np.ndarray:
    """Positions of the 120-message motion every valid corpus MCAP was written from."""
    return make_corpus().motion(120, 100.0)[1]


def expand(args: list[str], out: Path, good: GoodFiles) -> list[str]:
    subs = {"{cases}": str(CASES_DIR), "{robots}": str(ROBOTS), "{out}": str(out)}
    expanded = []
    for arg in args:
        for key, value in subs.items():
            arg = arg.replace(key, value)
        for name in ("good_model", "good_states", "good_stack"):
            if "{" + name + "}" in arg:
                arg = arg.replace("{" + name + "}", str(good.get(name)))
        expanded.append(arg)
    return expanded


def files_under(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file())


def test_corpus_is_generated_and_current() -> None:
    """The committed corpus is exactly what make_corpus.py generates (no hand edits, no drift)."""
    assert len(CASES) >= 40
    assert make_corpus().main(["--check"]) == 0, "run tests/corpus/make_corpus.py"


def test_manifest_is_well_formed() -> None:
    ids = [c["id"] for c in CASES]
    assert len(ids) == len(set(ids))
    for c in CASES:
        assert c["description"], c["id"]
        assert "\n" not in c["description"], c["id"]
        assert c["exit_code"] in (0, 1, 2), c["id"]
        assert c["output"] in ("absent", "present"), c["id"]
        assert (c["exit_code"] == 0) == (c["output"] == "present"), c["id"]
        assert c["args"][0] in cli.list_commands(None), c["id"]  # type: ignore[arg-type]  # a group lists its commands without a context
        for arg in c["args"]:
            if arg.startswith("{cases}/"):
                first = arg.removeprefix("{cases}/").split("/")[0]
                assert (CASES_DIR / first).exists(), (c["id"], arg)
    categories = {c["category"] for c in CASES}
    assert {"csv", "mcap", "robot", "data", "stage", "output"} <= categories


def _named_file(case: dict) -> str | None:
    if "names" in case:
        return case["names"]
    for arg in case["args"][1:]:
        if arg.startswith("{cases}/"):
            return Path(arg).name
    return None


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(c, id=c["id"], marks=[pytest.mark.xfail(strict=True, reason=KNOWN_BUGS[c["id"]])])
        if c["id"] in KNOWN_BUGS
        else pytest.param(c, id=c["id"])
        for c in CASES
    ],
)
def test_case(case: dict, tmp_path: Path, good_files: GoodFiles, truth_positions: np.ndarray) -> None:
    out = tmp_path / "out"
    out.mkdir()
    before = files_under(CASES_DIR)
    args = expand(case["args"], out, good_files)
    result = run_cli(args)
    stderr = result.stderr
    context = f"dynid {' '.join(args)}\n--- stderr:\n{stderr}\n--- stdout:\n{result.stdout}"

    assert result.exit_code == case["exit_code"], context
    assert "Traceback" not in stderr, context
    assert "Traceback" not in result.stdout, context
    assert files_under(CASES_DIR) == before, "a run wrote into the input folder"
    said = [line for line in stderr.splitlines() if line.strip()]
    repeated = sorted({line for line in said if said.count(line) > 1})
    assert not repeated, f"lines repeated on stderr: {repeated}\n{context}"
    fragments = [f.lower() for f in case.get("message", [])]

    if case["exit_code"] == 0:
        for fragment in fragments:
            assert fragment in stderr.lower(), context
        written = files_under(out)
        assert written, context
        assert not [p for p in written if p.name.endswith(".part")], context
        if case["category"] == "mcap" and case["args"][0] == "ingest":
            _check_positions(out / "log.csv", truth_positions)
        return

    errors = [line for line in said if line.startswith("Error:")]
    assert len(errors) == 1, context
    error = errors[0]
    assert said[-1] == error, f"the error is not the last thing said\n{context}"
    # click's own usage errors (exit 2) come with its "Usage:" and "Try ... --help" lines.
    allowed = ("WARNING: ", "Usage: ", "Try ") if case["exit_code"] == 2 else ("WARNING: ",)
    chatter = [line for line in said if line != error and not line.startswith(allowed)]
    assert not chatter, f"a failed run said more than its error and warnings: {chatter}\n{context}"
    assert len(error) <= MAX_ERROR_LINE, context
    assert result.stdout == "", f"data or messages on stdout for a failed run\n{context}"
    for fragment in fragments:
        assert fragment in error.lower(), f"{fragment!r} not in the error line\n{context}"
    for fragment in case.get("forbid", []):
        assert fragment.lower() not in error.lower(), (
            f"{fragment!r} (wrong advice) in the error line\n{context}"
        )
    named = _named_file(case)
    if named:
        assert named in error, f"the error does not name {named}\n{context}"
    leftovers = files_under(out)
    assert not leftovers, f"output left behind: {[str(p.relative_to(out)) for p in leftovers]}\n{context}"


def _check_positions(path: Path, truth: np.ndarray) -> None:
    """The positions read from a valid MCAP are the ones written, at the times written (100 Hz)."""
    from dynid.pipeline.logs.ingest import read_log_csv

    log = read_log_csv(path)
    assert log.joint_names == ("joint1", "joint2")
    k = np.rint(log.t * 100.0).astype(int) + int(np.rint((log.t_ns[0] - 1_700_000_000_000_000_000) * 1e-7))
    assert np.all(np.abs(log.t * 100.0 - np.rint(log.t * 100.0)) < 1e-6)
    assert np.all(np.diff(k) == 1), "samples missing or repeated"
    np.testing.assert_allclose(log.position, truth[k], rtol=0, atol=1e-12)
