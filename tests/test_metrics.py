"""Regret and runtime definitions on hand-computed cases."""

import math

import numpy as np
import pytest

from pogo_cli.core import metrics

OPT = 0.12
VALUES = [0.05, 0.10, 0.08, 0.1188, 0.11999, 0.12]


def test_best_so_far_and_simple_regret():
    assert metrics.best_so_far(VALUES).tolist() == [0.05, 0.10, 0.10, 0.1188, 0.11999, 0.12]
    np.testing.assert_allclose(metrics.simple_regret(VALUES, OPT),
                               [0.07, 0.02, 0.02, 0.0012, 0.00001, 0.0], atol=1e-15)
    np.testing.assert_allclose(metrics.relative(metrics.simple_regret(VALUES, OPT), OPT),
                               [0.07 / 0.12, 0.02 / 0.12, 0.02 / 0.12, 0.01, 0.00001 / 0.12, 0.0], atol=1e-12)
    assert metrics.regret_at(VALUES, OPT, [1, 3, 6, 10]) == pytest.approx([0.07, 0.02, 0.0, None], abs=1e-15)


def test_inference_regret():
    assert metrics.inference_regret(0.1188, OPT) == pytest.approx(0.0012)
    assert metrics.inference_regret(OPT, OPT) == 0.0


def test_negative_regret_means_the_ground_truth_is_wrong():
    with pytest.raises(metrics.GroundTruthError, match="above the stored optimum 0.12: the ground truth is wrong"):
        metrics.simple_regret([0.05, 0.1201], OPT)
    with pytest.raises(metrics.GroundTruthError):
        metrics.inference_regret(0.13, OPT)
    # Round-off at the optimum itself is not an error.
    assert metrics.inference_regret(OPT * (1 + 1e-12), OPT) == 0.0


def test_evaluations_to_target():
    assert metrics.evaluations_to_target(VALUES, OPT, 0.2) == 2      # regret 0.02 <= 0.024
    assert metrics.evaluations_to_target(VALUES, OPT, 0.01) == 4     # 0.0012 <= 0.0012
    assert metrics.evaluations_to_target(VALUES, OPT, 0.001) == 5    # 1e-5 <= 1.2e-4
    assert metrics.evaluations_to_target([0.05, 0.06], OPT, 0.001) is None


def test_average_runtime_counts_failures_at_their_whole_budget():
    # Three seeds of budget 100: successes after 10 and 30 evaluations, one failure.
    assert metrics.average_runtime([10, 30, None], [100, 100, 100]) == (10 + 30 + 100) / 2
    assert metrics.average_runtime([5], [100]) == 5.0
    assert math.isinf(metrics.average_runtime([None, None], [100, 100]))


def test_runtime_ecdf():
    ecdf = metrics.runtime_ecdf([10, 30, None, 5], [1, 5, 10, 29, 30, 1000])
    assert ecdf.tolist() == [0.0, 0.25, 0.5, 0.5, 0.75, 0.75]
