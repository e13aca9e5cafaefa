"""The twin's match shares: all features, and the detector's own (free edges apart)."""

import numpy as np

from gradedge.experiments.twin.detectors import _match_share, _own  # noqa: PLC2701 - the functions under test


def test_own_match_share_leaves_the_free_edges_out():
    # scan 0: real features at 10 (own), 50 (free); twin at 11 and 90: the own one matches
    # within 2 beams, the free one does not
    real = [(np.array([10, 50]), np.array([False, True]))]
    twin = [(np.array([11, 90]), np.array([False, False]))]
    assert _match_share(real, twin) == 0.5
    assert _match_share(_own(real), twin) == 1.0
    assert _own(real)[0][0].tolist() == [10]
