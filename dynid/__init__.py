"""The `dynid` package: its sub-packages live in the top-level folders cli/, pipeline/ and
trajectories/ (see setup.py); this folder holds only what belongs to the root package itself,
`__main__` for ``python -m dynid``."""
