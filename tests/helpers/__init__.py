"""Helpers shared by the test modules, one copy each (pytest's `pythonpath = ["tests"]` makes
`helpers` importable; tests/ itself is not a package).

- `helpers.oracles`: where the shipped robots, the real KUKA logs and the console script are;
  Pinocchio as a required oracle (see conftest.py for the opt-outs).
- `helpers.kinematics`: forward kinematics written out with scipy rotations, independent of dynid.
- `helpers.logs`: synthetic logs and writers for CSV, MCAP and rosbag2 bags.
- `helpers.identify`: known-truth sums of sines and exact torques for the identification tests.
- `helpers.physical`: perturbed, physically consistent truths, payloads and current logs for the
  consistency, export, payload and drive-gain tests.
- `helpers.simulate`: analytic trajectories and a naive sequential reference simulator.
- `helpers.cli`: the bad-input contract of a failing command (exit 1, one line, no output).
- `helpers.errors`: the same contract for a library call (one typed error, one line).
- `helpers.corpus`: the bad-input corpus generator, loaded once by path.
- `helpers.robots`: the sample robots read as plain TOML, their assumed geometry checked.
"""
