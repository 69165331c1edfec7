"""Logs that cannot identify the model (identify and differentiate on the shipped 2R)."""

from __future__ import annotations

import numpy as np

from .registry import Case, Corpus, identify
from .signals import GoodLog, canonical, csv_text, torques


def add_data_cases(corpus: Corpus, log: GoodLog) -> None:
    """The data cases, made from the good log."""
    _unexcited_cases(corpus, log)
    _differentiate_cases(corpus, log)


def _log_of(qq: np.ndarray, tt: np.ndarray) -> str:
    """A canonical CSV of positions `qq` at times `tt`, with the torques of their derivatives."""
    qd_n = np.gradient(qq, tt, axis=0)
    qdd_n = np.gradient(qd_n, tt, axis=0)
    h, r = canonical(tt, qq, torques(qq, qd_n, qdd_n))
    return csv_text(h, r)


def _unexcited_cases(corpus: Corpus, log: GoodLog) -> None:
    """Motions that leave parameters unexcited, too few samples, no torque."""
    t, q, header, rows = log.t, log.q, log.header, log.rows
    frozen = q.copy()
    frozen[:, 1] = 0.4
    corpus.add(
        Case(
            "data_joint_never_moves",
            "data",
            "joint2 never moves: its parameters are not excited",
            identify("data_joint_never_moves.csv"),
            message=["joint2"],
        ),
        "data_joint_never_moves.csv",
        _log_of(frozen, t),
    )
    static = np.tile(np.array([[0.2, -0.3]]), (len(t), 1))
    corpus.add(
        Case(
            "data_static_log",
            "data",
            "a log where nothing moves",
            identify("data_static_log.csv"),
            message=["excit"],
        ),
        "data_static_log.csv",
        _log_of(static, t),
    )
    corpus.add(
        Case(
            "data_shorter_than_filter",
            "data",
            "12 samples, shorter than the filter needs",
            identify("data_shorter_than_filter.csv"),
            message=["short"],
        ),
        "data_shorter_than_filter.csv",
        csv_text(header, rows[:12]),
    )
    mono = q.copy()
    mono[:, 1] = -2.5 + 5.0 * t / t[-1]
    corpus.add(
        Case(
            "data_one_direction",
            "data",
            "joint2 turns one way at one speed: its offset column is left out (it equals the Coulomb one), "
            "but viscous and Coulomb friction still coincide (rank-deficient)",
            identify("data_one_direction.csv"),
            message=["joint2.Fv", "one direction only"],
        ),
        "data_one_direction.csv",
        _log_of(mono, t),
    )
    corpus.add(
        Case(
            "data_no_torque",
            "data",
            "a log with positions only: nothing to fit",
            identify("data_no_torque.csv"),
            forbid=["dynid differentiate"],
            message=["effort"],
        ),
        "data_no_torque.csv",
        csv_text(header[:3], rows[:, :3]),
    )


def _differentiate_cases(corpus: Corpus, log: GoodLog) -> None:
    """A hole in the time axis, too few samples, a cutoff above Nyquist."""
    header, rows = log.header, log.rows
    gap = rows.copy()
    gap[400:, 0] += 5.0
    corpus.add(
        Case(
            "data_huge_gap",
            "data",
            "a 5 s hole in the middle of the log (refused, not interpolated)",
            [
                "differentiate",
                "{robots}/planar_2r.toml",
                "{cases}/data_huge_gap.csv",
                "-o",
                "{out}/states.csv",
            ],
            message=["gap"],
        ),
        "data_huge_gap.csv",
        csv_text(header, gap),
    )
    corpus.add(
        Case(
            "data_differentiate_short",
            "data",
            "differentiate a 12-sample log",
            [
                "differentiate",
                "{robots}/planar_2r.toml",
                "{cases}/data_shorter_than_filter.csv",
                "-o",
                "{out}/states.csv",
            ],
            message=["short"],
            names="data_shorter_than_filter.csv",
        )
    )
    corpus.add(
        Case(
            "data_cutoff_above_nyquist",
            "data",
            "--cutoff 80 Hz on a 100 Hz log",
            [
                "differentiate",
                "{robots}/planar_2r.toml",
                "{cases}/good_log.csv",
                "-o",
                "{out}/states.csv",
                "--cutoff",
                "80",
            ],
            message=["cutoff"],
            names="",
        )
    )
