"""The eigenvalue tracks' setup and the pairing of identified eigenvalues with the true ones
(testbench.campaign.identification): which samples a track keeps, and the closest of the two
orders of a pair, worked by hand."""

import numpy as np

from estimators.edwm import EDWMParams
from testbench.campaign.identification import TrackSetup, paired_with_truth


def test_a_track_keeps_every_every_th_sample_ending_each_block():
    setup = TrackSetup("c", ("csir",), EDWMParams(), EDWMParams(), {}, 1e-3, 10)
    np.testing.assert_array_equal(setup.sample_index(35), [9, 19, 29])
    assert setup.sample_index(9).size == 0


def test_each_pair_takes_the_order_closest_to_the_truth():
    true = np.array([[0.9 + 0.1j, 0.5], [0.9, 0.5], [0.9, 0.5], [0.9, 0.5]])
    est = np.array(
        [
            [0.52, 0.88 + 0.1j],  # swapped: |0.52-0.5| + |0.88+0.1j-(0.9+0.1j)| = 0.04 < 0.76
            [0.89, 0.51],  # already in order
            [0.7, 0.7],  # a tie: the given order
            [np.nan, 0.9],  # not finite: the given order
        ]
    )
    got = paired_with_truth(est, true)
    np.testing.assert_array_equal(got[0], [0.88 + 0.1j, 0.52])
    np.testing.assert_array_equal(got[1], est[1])
    np.testing.assert_array_equal(got[2], est[2])
    np.testing.assert_array_equal(got[3], est[3])
    assert est[0, 0] == 0.52  # the input is not changed
