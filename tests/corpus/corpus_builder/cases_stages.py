"""Stage files dynid must refuse: regressor archives, model JSON, trajectories and their options."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np

from .registry import JOINTS, ROBOT, Case, Corpus
from .signals import csv_text, motion


def add_stage_cases(corpus: Corpus) -> None:
    """The stage-file cases (regressor .npz, model.json, trajectory CSV), in manifest order."""
    _pickle_cases(corpus)
    _archive_cases(corpus)
    _model_cases(corpus)
    _trajectory_cases(corpus)


def _pickle_cases(corpus: Corpus) -> None:
    """A raw log given to regressor; .npz files that are pickles or text."""
    corpus.add(
        Case(
            "regressor_not_states",
            "stage",
            "a raw log (no qd_/qdd_) given to regressor",
            ["regressor", ROBOT, "{cases}/good_log.csv", "-o", "{out}/reg.npz"],
            message=["velocity"],
            names="good_log.csv",
        )
    )
    obj = np.empty(2, dtype=object)
    obj[:] = [{"a": 1}, "b"]
    buf = io.BytesIO()
    np.savez(buf, header=np.array('{"format": "dynid-stack"}'), r_factors=obj)
    corpus.add(
        Case(
            "solve_pickled_npz",
            "stage",
            "an .npz with a pickled object array (never unpickled)",
            ["solve", "{cases}/solve_pickled_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_pickled_npz.npz",
        buf.getvalue(),
    )
    corpus.add(
        Case(
            "solve_text_npz",
            "stage",
            "a text file named .npz",
            ["solve", "{cases}/solve_text_npz.npz", "-o", "{out}/model.json"],
            forbid=["allow_pickle"],
            message=["npz"],
        ),
        "solve_text_npz.npz",
        "this is not a numpy archive\n",
    )


def _archive_cases(corpus: Corpus) -> None:
    """Zip archives that are not dynid's: no arrays, foreign arrays, cut in half."""
    zbuf = io.BytesIO()
    with zipfile.ZipFile(zbuf, "w") as zf:
        zf.writestr(zipfile.ZipInfo("hello.txt", date_time=(1980, 1, 1, 0, 0, 0)), "not an array")
    corpus.add(
        Case(
            "solve_zip_not_npz",
            "stage",
            "a zip archive without arrays",
            ["solve", "{cases}/solve_zip_not_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_zip_not_npz.npz",
        zbuf.getvalue(),
    )
    abuf = io.BytesIO()
    np.savez(abuf, a=np.arange(3.0))
    corpus.add(
        Case(
            "solve_foreign_npz",
            "stage",
            "somebody else's .npz (arrays, no dynid header)",
            ["solve", "{cases}/solve_foreign_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_foreign_npz.npz",
        abuf.getvalue(),
    )
    tbuf = abuf.getvalue()
    corpus.add(
        Case(
            "solve_truncated_npz",
            "stage",
            "an .npz cut in half",
            ["solve", "{cases}/solve_truncated_npz.npz", "-o", "{out}/model.json"],
            message=["npz"],
        ),
        "solve_truncated_npz.npz",
        tbuf[: len(tbuf) // 2],
    )


def _model_cases(corpus: Corpus) -> None:
    """model.json files that are not JSON or not a model, or do not fit the robot or the log."""
    corpus.add(
        Case(
            "report_not_json",
            "stage",
            "a model.json that is not JSON",
            ["report", "{cases}/report_not_json.json", "-o", "{out}/report.md"],
            message=["json"],
        ),
        "report_not_json.json",
        "{'parameters': [1, 2,\n",
    )
    corpus.add(
        Case(
            "report_foreign_json",
            "stage",
            "valid JSON that is not a dynid model",
            ["report", "{cases}/report_foreign_json.json", "-o", "{out}/report.html"],
            message=["model"],
        ),
        "report_foreign_json.json",
        json.dumps({"parameters": [1, 2, 3]}) + "\n",
    )
    corpus.add(
        Case(
            "predict_other_robot",
            "stage",
            "a 2R model.json used with the PR robot",
            ["predict", "{robots}/pr.toml", "{good_model}", "{cases}/good_log.csv", "-o", "{out}/pred.csv"],
            message=["joint"],
            names="model.json",
        )
    )
    corpus.add(
        Case(
            "validate_log_other_robot",
            "stage",
            "validate on a log whose joints are not the robot's",
            ["validate", ROBOT, "{good_model}", "{cases}/csv_unknown_joints.csv"],
            message=["joint1"],
            names="csv_unknown_joints.csv",
        )
    )


def _trajectory_cases(corpus: Corpus) -> None:
    """Trajectories of another robot or with NaN; trajectory options that cannot be met."""
    traj_t, traj_q, traj_qd, traj_qdd = motion(300, 100.0)
    th = ["t", *(f"{p}_{j}" for p in ("q", "qd", "qdd") for j in JOINTS)]
    traj = np.hstack([traj_t[:, None], traj_q, traj_qd, traj_qdd])
    corpus.add(
        Case(
            "simulate_traj_other_robot",
            "stage",
            "a 2R trajectory given to the PR robot",
            ["simulate", "{robots}/pr.toml", "{cases}/simulate_traj_2r.csv", "-o", "{out}/log.csv"],
            message=["rail"],
            names="simulate_traj_2r.csv",
        ),
        "simulate_traj_2r.csv",
        csv_text(th, traj),
    )
    bad_traj = traj.copy()
    bad_traj[120:, 2] = np.nan
    corpus.add(
        Case(
            "simulate_traj_nan",
            "stage",
            "a trajectory with NaN positions",
            ["simulate", ROBOT, "{cases}/simulate_traj_nan.csv", "-o", "{out}/log.mcap"],
            message=["q_joint2"],
        ),
        "simulate_traj_nan.csv",
        csv_text(th, bad_traj),
    )
    corpus.add(
        Case(
            "trajectory_start_outside_limits",
            "stage",
            "--start 5,0 is outside joint1's limits [-3, 3]",
            ["trajectory", ROBOT, "-o", "{out}/traj.csv", "--duration", "4", "--start", "5,0"],
            message=["joint1"],
            names="",
        )
    )
    corpus.add(
        Case(
            "trajectory_limits_too_tight",
            "stage",
            "a 1e-4 rad/s velocity limit cannot excite anything",
            ["trajectory", ROBOT, "-o", "{out}/traj.csv", "--duration", "4", "--velocity-limit", "1e-4"],
            message=["limit"],
            names="",
        )
    )
