"""Real data: identify the KUKA LWR4+ on two logs, validate on the third (README reference figures)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli

MAPPING = ["--time", "t", "--position", "q{i}", "--velocity", "dq{i}", "--effort", "tau{i}"]
# README: rigid body + viscous, Coulomb and offset friction, identified on files 2+3 after an 8 Hz
# zero-phase Butterworth, validated on file 1: relative RMS error per joint (%), two digits.
REFERENCE_PCT = np.array([27, 0.9, 8.9, 2.5, 25, 30, 73])


@pytest.fixture(scope="module")
def identified(kuka_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("kuka")
    logs = [kuka_dir / "measurements_2.csv", kuka_dir / "measurements_3.csv"]
    res = CliRunner().invoke(
        cli,
        [
            "identify",
            str(kuka_dir / "kuka_lwr4.urdf"),
            *map(str, logs),
            "-o",
            str(out),
            *MAPPING,
            "--cutoff",
            "8",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.stderr
    return out, json.loads(res.stdout)


def test_structure_matches_the_reference(identified):
    _, summary = identified
    # The README's 43 inertial base parameters (+ 21 friction); the armatures of joints 1 and 2 are
    # regrouped with link inertias, the other five are extra columns the reference did not have.
    inertial = [
        p
        for p in summary["parameters"]
        if p["name"].split(".")[1].rstrip("R") not in ("Fv", "Fc", "Fo", "Ia")
    ]
    assert len(inertial) == 43
    assert summary["data_rank"] == summary["rank"]


def test_validation_on_the_third_log_matches_the_reference(identified, kuka_dir):
    out, _ = identified
    res = CliRunner().invoke(
        cli,
        [
            "validate",
            str(kuka_dir / "kuka_lwr4.urdf"),
            str(out / "model.json"),
            str(kuka_dir / "measurements_1.csv"),
            *MAPPING,
            "--json",
        ],
    )
    assert res.exit_code == 0, res.stderr
    rel = np.array([r["rel_rms"] for r in json.loads(res.stdout)["per_joint"]]) * 100
    # "At least match": within the reference's rounding (two significant digits).
    assert np.all(rel <= REFERENCE_PCT * 1.05), rel.round(2)


def test_weak_joints_are_flagged(identified):
    _, summary = identified
    poor = {p["name"] for p in summary["parameters"] if p["flag"] == "poor"}
    # Joints 1 and 5-7 carry < 1.5 N·m RMS: many of their parameters cannot be determined.
    for joint in ("lwr_0_joint", "lwr_4_joint", "lwr_5_joint", "lwr_6_joint"):
        assert any(name.startswith(joint + ".") for name in poor), joint
    assert len(poor) >= 20
