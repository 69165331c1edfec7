"""The shipped sample robots read as plain TOML, with the geometry the hand derivations rest on checked."""

from __future__ import annotations

import tomllib

from helpers.oracles import ROBOTS


def pr_toml() -> tuple[dict, dict, dict]:
    """pr.toml read with `tomllib` (not dynid's loader): the whole file, the rail and the arm table.

    Asserts the frames the closed forms and the hand-written URDF assume, so an edited robot file
    fails loudly instead of being compared with the wrong formula: modified DH, a prismatic rail
    with α = a = θ = d = 0 (it slides along the base z), then a revolute arm with α = −90° and
    a = d = θ = 0 (it turns about the base y).
    """
    data = tomllib.loads((ROBOTS / "pr.toml").read_text(encoding="utf-8"))
    rail, arm = data["joint"]
    assert data["convention"] == "modified"
    assert (rail["type"], arm["type"]) == ("prismatic", "revolute")
    assert rail["a"] == rail["alpha"] == rail["d"] == rail["theta"] == 0.0
    assert arm["a"] == arm["d"] == arm["theta"] == 0.0
    assert arm["alpha_deg"] == -90.0
    return data, rail, arm
