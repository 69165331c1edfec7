"""Merging regressor stacks: equal to one stack of all the data; mismatches refused; `solve A B C`."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import ModelFileError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import solve
from dynid.pipeline.estimation.merge import merge_factors, merge_stacks
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.stack import stack_chunks, stack_log, write_stack
from dynid.pipeline.model.load import load_robot
from helpers.identify import state_log, with_friction

OPTS = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)


@pytest.fixture(scope="module")
def ur5(robots_dir):
    return with_friction(load_robot(robots_dir / "ur5.urdf"))


@pytest.fixture(scope="module")
def base(ur5):
    return find_base_parameters(ur5, OPTS, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def log(ur5):
    return state_log(ur5, 30.0, 100.0, noise=np.linspace(0.05, 0.3, ur5.n_dof))


@pytest.fixture(scope="module")
def parts(ur5, base, log):
    """The log cut into four uneven pieces, each stacked on its own."""
    cuts = [0, 700, 1200, 2300, log.n_samples]
    pieces = []
    for a, b in itertools.pairwise(cuts):
        sl = slice(a, b)
        pieces.append(
            log.replace(
                t_ns=log.t_ns[sl],
                position=log.position[sl],
                velocity=log.velocity[sl],
                acceleration=log.acceleration[sl],
                effort=log.effort[sl],
            )
        )
    return [stack_log(ur5, p, OPTS, base) for p in pieces]


def test_factor_merge_adds_gram_matrices_and_is_associative():
    rng = np.random.default_rng(3)
    a, b, c = (np.linalg.qr(rng.normal(size=(3, 50, 6)), mode="r") for _ in range(3))
    left = merge_factors(merge_factors(a, b), c)
    right = merge_factors(a, merge_factors(b, c))
    gram = sum(np.einsum("nki,nkj->nij", x, x) for x in (a, b, c))
    for r in (left, right):
        np.testing.assert_allclose(np.einsum("nki,nkj->nij", r, r), gram, rtol=1e-12, atol=1e-12 * gram.max())


def test_merged_equals_one_stack_of_all_data(ur5, base, log, parts):
    whole = stack_log(ur5, log, OPTS, base)
    merged = merge_stacks(parts)
    assert merged.rows.tolist() == whole.rows.tolist()
    for i in range(ur5.n_dof):
        g_m = merged.r_factors[i].T @ merged.r_factors[i]
        g_w = whole.r_factors[i].T @ whole.r_factors[i]
        np.testing.assert_allclose(g_m, g_w, rtol=0, atol=1e-10 * np.abs(g_w).max())
    est_m, est_w = solve(merged), solve(whole)
    np.testing.assert_allclose(
        est_m.values, est_w.values, rtol=1e-10, atol=1e-10 * np.abs(est_w.values).max()
    )
    np.testing.assert_allclose(merged.motion.qd_rms, whole.motion.qd_rms, rtol=1e-12)
    np.testing.assert_array_equal(merged.motion.q_min, whole.motion.q_min)
    np.testing.assert_array_equal(merged.motion.qd_max, whole.motion.qd_max)
    assert merged.summary.n_samples == log.n_samples
    # Merging in another grouping gives the same estimate (associativity of the reduction).
    regrouped = merge_stacks([merge_stacks(parts[:2]), merge_stacks(parts[2:])])
    np.testing.assert_allclose(
        solve(regrouped).values, est_w.values, rtol=1e-10, atol=1e-10 * np.abs(est_w.values).max()
    )


def test_mismatched_options_are_refused(ur5, log, parts):
    other = RegressorOptions(friction=("viscous",), armature=True)
    base2 = find_base_parameters(ur5, other, rng=np.random.default_rng(0))
    odd = stack_log(ur5, log, other, base2)
    with pytest.raises(ModelFileError, match=r"b\.npz: the regressor options differ .*--friction"):
        merge_stacks([parts[0], odd], ["a.npz", "b.npz"])


def test_other_robot_is_refused(robots_dir, parts):
    panda = with_friction(load_robot(robots_dir / "panda.urdf"))
    base_p = find_base_parameters(panda, OPTS, rng=np.random.default_rng(0))
    odd = stack_log(panda, state_log(panda, 5.0, 100.0), OPTS, base_p)
    with pytest.raises(ModelFileError, match="the joints differ"):
        merge_stacks([parts[0], odd], ["a.npz", "b.npz"])


def test_solve_command_merges_files(tmp_path, ur5, base, log, parts):
    paths = []
    for k, part in enumerate(parts):
        paths.append(tmp_path / f"reg{k}.npz")
        write_stack(paths[-1], part)
    whole = tmp_path / "whole.npz"
    write_stack(whole, stack_log(ur5, log, OPTS, base))
    runner = CliRunner()
    res = runner.invoke(cli, ["-q", "solve", *map(str, paths), "-o", str(tmp_path / "m.json")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["-q", "solve", str(whole), "-o", str(tmp_path / "w.json")])
    assert res.exit_code == 0, res.output
    m, w = read_model(tmp_path / "m.json"), read_model(tmp_path / "w.json")
    np.testing.assert_allclose(m.values, w.values, rtol=1e-10, atol=1e-10 * np.abs(w.values).max())


def test_solve_command_refuses_mismatch_with_one_line(tmp_path, ur5, log, parts):
    other = RegressorOptions(friction=("viscous",), armature=False)
    base2 = find_base_parameters(ur5, other, rng=np.random.default_rng(0))
    write_stack(tmp_path / "a.npz", parts[0])
    write_stack(tmp_path / "b.npz", stack_log(ur5, log, other, base2))
    res = CliRunner().invoke(
        cli, ["solve", str(tmp_path / "a.npz"), str(tmp_path / "b.npz"), "-o", str(tmp_path / "m.json")]
    )
    assert res.exit_code == 1
    assert "b.npz: the regressor options differ" in res.stderr
    assert "Traceback" not in res.output
    assert not (tmp_path / "m.json").exists()


def test_rows_away_from_reversals_merge_like_the_rows(ur5, base, log):
    """The reversal-bias subset of merged parts is the subset of one stack of all the data."""
    smear = np.full(ur5.n_dof, 0.05)
    cuts = [0, 900, 2100, log.n_samples]
    pieces = [_slice(log, a, b) for a, b in itertools.pairwise(cuts)]
    parts = [stack_chunks(ur5, [p], OPTS, base, rows=RowSelection(), filter_smear_s=smear) for p in pieces]
    whole = stack_chunks(ur5, [log], OPTS, base, rows=RowSelection(), filter_smear_s=smear)
    merged = merge_stacks(parts)
    assert merged.away_from_reversals is not None
    assert whole.away_from_reversals is not None
    away_m, away_w = merged.away_from_reversals, whole.away_from_reversals
    assert away_m.rows.tolist() == away_w.rows.tolist()
    # Fewer rows than all kept ones: the subset really leaves the reversals out.
    assert np.all(away_w.rows < whole.rows)
    for i in range(ur5.n_dof):
        g_m = away_m.r_factors[i].T @ away_m.r_factors[i]
        g_w = away_w.r_factors[i].T @ away_w.r_factors[i]
        np.testing.assert_allclose(g_m, g_w, rtol=0, atol=1e-10 * np.abs(g_w).max())
    # (σ itself differs a little: the residual blocks that τ is measured on are cut per part.)
    assert solve(merged).reversal_bias is not None
    # A part without the subset (an older regressor file) leaves the merge without it.
    assert merge_stacks([parts[0], replace(parts[1], away_from_reversals=None)]).away_from_reversals is None


def _slice(log, a, b):
    sl = slice(a, b)
    return log.replace(
        t_ns=log.t_ns[sl],
        position=log.position[sl],
        velocity=log.velocity[sl],
        acceleration=log.acceleration[sl],
        effort=log.effort[sl],
    )
