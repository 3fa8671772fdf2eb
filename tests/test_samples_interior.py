"""Samples.interior: which samples' derivative window lies inside one phase (gaitcli.samples)."""

import numpy as np

from gaitcli.samples import Samples, _interior


def test_interior_excludes_half_a_window_around_every_phase_change_and_the_cycle_ends():
    labels = np.array([1] * 10 + [2] * 6 + [3] * 10)
    near = ~_interior(labels, 2)
    # changes between frames 9|10 and 15|16; cycle ends at 0 and 25
    assert np.flatnonzero(near).tolist() == [0, 1, 8, 9, 10, 11, 14, 15, 16, 17, 24, 25]
    assert _interior(labels, 0).all()  # a one-frame window blends nothing


def _samples(phase, interior):
    n = len(phase)
    return Samples(np.zeros((n, 2)), np.arange(2 * n, dtype=float).reshape(n, 2), np.zeros(n, int),
                   np.full(n, "left"), np.asarray(phase), np.zeros(n, int), ("S",), np.asarray(interior))


def test_interior_samples_keeps_a_phase_without_interior_samples_whole():
    s = _samples([1, 1, 1, 2, 2, 3, 3, 3], [False, True, False, False, False, False, True, True])
    kept = s.interior_samples()
    assert kept.phase.tolist() == [1, 2, 2, 3, 3]  # phase 2 has none: all of it is kept
    assert kept.U[:, 0].tolist() == [2.0, 6.0, 8.0, 12.0, 14.0]
    assert kept.select(np.ones(kept.n, bool)).interior.tolist() == [True, False, False, True, True]
    unknown = Samples(s.X, s.U, s.subject, s.side, s.phase, s.cycle, s.subjects)
    assert unknown.interior_samples().n == s.n
