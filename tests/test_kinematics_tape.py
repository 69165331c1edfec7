"""The recorded-recursion tape's linear-combination primitive against plain numpy.

`Tape.lin` folds constant coefficients (zeros, ±1) away while recording, so the replayed
program differs in shape from the expression it stands for; random expressions check that
the replay still computes exactly that expression, with and without output and scratch
buffers.
"""

from __future__ import annotations

import numpy as np
from dynid.pipeline.dynamics.tape import Tape


def test_lin_replays_random_linear_combinations():
    rng = np.random.default_rng(0)
    m = 4
    for _ in range(500):
        tape = Tape(np.empty((16, m)))
        k = int(rng.integers(1, 5))
        terms, expect = [], np.zeros(m)
        for _ in range(k):
            coef = float(rng.choice([1.0, -1.0, 2.5, -0.5, 0.0]))
            kind = int(rng.integers(0, 3))
            x, f = rng.standard_normal(m), rng.standard_normal(m)
            if kind == 0:
                terms.append((coef, x))
                expect += coef * x
            elif kind == 1:
                terms.append((coef, x, f))
                expect += coef * x * f
            else:
                c = float(rng.standard_normal())
                terms.append((coef, c))
                expect += coef * c
        out = np.empty(m) if rng.random() < 0.5 else None
        scratch = np.empty(m) if rng.random() < 0.5 else None
        result = tape.lin(terms, out, scratch)
        tape.run()
        value = result if isinstance(result, np.ndarray) else np.full(m, result)
        np.testing.assert_allclose(value, expect, rtol=1e-14, atol=1e-14)
