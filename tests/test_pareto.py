"""Pareto fronts, hypervolume and IGD+ on hand-computed cases and brute force."""

import itertools
import math

import numpy as np
import pytest

from pogo_cli.core import pareto

MAX, MIN = "maximize", "minimize"
# Height (m, maximised) and energy (J, minimised), the mix the CLI sees.
HEIGHT_ENERGY = (MAX, MIN)


# --- brute-force references ------------------------------------------------

def brute_non_dominated(points, directions):
    """O(n^2) definition: not dominated by any row, first of its duplicates, no NaN."""
    losses = np.asarray(points, dtype=float) * np.array([-1.0 if d == MAX else 1.0 for d in directions])
    mask = np.zeros(len(losses), dtype=bool)
    for i, row in enumerate(losses):
        if np.isnan(row).any():
            continue
        beaten = False
        for j, other in enumerate(losses):
            if j == i or np.isnan(other).any():
                continue
            dominates = (other <= row).all() and (other < row).any()
            earlier_duplicate = j < i and (other == row).all()
            if dominates or earlier_duplicate:
                beaten = True
                break
        mask[i] = not beaten
    return mask


def brute_hypervolume(losses, reference):
    """Exact volume on the grid of distinct coordinates (minimisation form).

    Between consecutive distinct coordinates domination is constant, so a
    grid cell is dominated iff some point is <= its lower corner.
    """
    losses = losses[(losses < reference).all(axis=1)]
    if len(losses) == 0:
        return 0.0
    axes = [np.unique(np.append(losses[:, k], reference[k])) for k in range(losses.shape[1])]
    total = 0.0
    for cell in itertools.product(*[range(len(axis) - 1) for axis in axes]):
        lower = np.array([axes[k][i] for k, i in enumerate(cell)])
        upper = np.array([axes[k][i + 1] for k, i in enumerate(cell)])
        if (losses <= lower).all(axis=1).any():
            total += float(np.prod(upper - lower))
    return total


def random_points(seed, n, m, decimals=1):
    # Rounding to one decimal makes ties and exact duplicates common.
    rng = np.random.default_rng(seed)
    points = np.round(rng.random((n, m)), decimals)
    directions = tuple(rng.choice([MAX, MIN], size=m))
    return points, directions


# --- non_dominated ------------------------------------------------------------

def test_non_dominated_hand_case_with_duplicates_and_nan():
    points = np.array([
        [3.0, 5.0],     # 0 front: the tallest below 9 J
        [2.0, 2.0],     # 1 front
        [3.0, 5.0],     # 2 duplicate of 0: only the first is kept
        [1.0, 3.0],     # 3 dominated by 1 (2 m >= 1 m, 2 J <= 3 J)
        [np.nan, 1.0],  # 4 failed evaluation
        [4.0, 9.0],     # 5 front: the tallest
        [2.0, 6.0],     # 6 dominated by 0 (3 m > 2 m, 5 J < 6 J)
        [0.5, 1.0],     # 7 front: the cheapest
        [2.0, 2.5],     # 8 dominated by 1: same height, more energy
    ])
    assert pareto.non_dominated(points, HEIGHT_ENERGY).tolist() == [
        True, True, False, False, False, True, False, True, False]
    # Flipped (lowest, costliest): (0.5, 1) is the lowest, (1, 3) the lowest
    # above 1 J, (2, 6) above 3 J, (4, 9) the costliest; (3, 5) is beaten by
    # (2, 6), and (2, 2), (2, 2.5) by (2, 6) too.
    flipped = (MIN, MAX)
    expected = [False, False, False, True, False, True, True, True, False]
    assert pareto.non_dominated(points, flipped).tolist() == expected
    assert brute_non_dominated(points, flipped).tolist() == expected


def test_non_dominated_edge_cases():
    assert pareto.non_dominated(np.empty((0, 2)), HEIGHT_ENERGY).tolist() == []
    assert pareto.non_dominated([], HEIGHT_ENERGY).tolist() == []
    assert pareto.non_dominated([[np.nan, np.nan]], HEIGHT_ENERGY).tolist() == [False]
    # All duplicates: only the first survives, for 2 and for 3 objectives.
    assert pareto.non_dominated([[1.0, 1.0]] * 3, HEIGHT_ENERGY).tolist() == [True, False, False]
    assert pareto.non_dominated([[1.0, 1.0, 1.0]] * 3, (MIN, MIN, MAX)).tolist() == [True, False, False]
    # One objective: the single best, first occurrence.
    assert pareto.non_dominated([[2.0], [5.0], [5.0], [1.0]], (MAX,)).tolist() == [False, True, False, False]
    # Infinite values are ordinary (if extreme) values.
    assert pareto.non_dominated([[np.inf, 9.0], [1.0, 1.0], [1.0, np.inf]], HEIGHT_ENERGY).tolist() == [
        True, True, False]


@pytest.mark.parametrize("objectives", [2, 3])
@pytest.mark.parametrize("seed", range(4))
def test_non_dominated_matches_brute_force(seed, objectives):
    points, directions = random_points(seed, 120, objectives)
    points[seed * 7] = np.nan
    expected = brute_non_dominated(points, directions)
    assert pareto.non_dominated(points, directions).tolist() == expected.tolist()


def test_non_dominated_large_two_objective_set():
    # 1,000 points on the anti-diagonal (all on the front) plus 49,000 points
    # strictly above it (all dominated): the sweep must find exactly the first.
    rng = np.random.default_rng(1)
    front_first = np.linspace(0.0, 1.0, 1000)
    front = np.column_stack([front_first, 1.0 - front_first])
    behind = rng.random((49_000, 2)) * 0.5 + 0.6   # each coordinate sum > 1.2
    points = np.concatenate([behind, front])
    mask = pareto.non_dominated(points, (MIN, MIN))
    assert mask.sum() == 1000 and mask[-1000:].all()


def test_directions_and_shapes_are_checked():
    with pytest.raises(ValueError, match="'maximize' or 'minimize'"):
        pareto.non_dominated([[1.0, 2.0]], (MAX, "max"))
    with pytest.raises(ValueError, match="got the string"):
        pareto.non_dominated([[1.0, 2.0]], "maximize")
    with pytest.raises(ValueError, match=r"an \(n, 2\) array"):
        pareto.non_dominated([[1.0, 2.0, 3.0]], HEIGHT_ENERGY)
    with pytest.raises(ValueError, match="reference: 2 values"):
        pareto.hypervolume([[1.0, 2.0]], [0.0], HEIGHT_ENERGY)


# --- hypervolume ----------------------------------------------------------------

# Reference: height 0 m (a lower bound, maximised), energy 10 J (an upper bound).
REFERENCE_2D = [0.0, 10.0]


def test_hypervolume_two_objectives_by_hand():
    # (3 m, 4 J): one box, 3 m wide (0..3) and 6 J tall (4..10) = 18 m*J.
    assert pareto.hypervolume([[3.0, 4.0]], REFERENCE_2D, HEIGHT_ENERGY) == 18.0
    # + (1 m, 1 J): box 1 x 9 = 9; overlap with the first 1 x 6 = 6: 18 + 9 - 6 = 21.
    assert pareto.hypervolume([[3.0, 4.0], [1.0, 1.0]], REFERENCE_2D, HEIGHT_ENERGY) == 21.0
    # + (2 m, 2 J): staircase of slabs 0..1 m x 9 J, 1..2 m x 8 J, 2..3 m x 6 J = 9 + 8 + 6 = 23.
    assert pareto.hypervolume([[3.0, 4.0], [1.0, 1.0], [2.0, 2.0]], REFERENCE_2D, HEIGHT_ENERGY) == 23.0
    # Order does not matter, and (1 m, 3 J) lies inside (2 m, 2 J)'s box, so it adds nothing.
    assert pareto.hypervolume([[1.0, 3.0], [2.0, 2.0], [1.0, 1.0], [3.0, 4.0]],
                              REFERENCE_2D, HEIGHT_ENERGY) == 23.0


def test_hypervolume_points_outside_the_reference_box_add_nothing():
    # Below 0 m, above 10 J, exactly at 0 m (a zero-width box) and NaN: all add 0.
    outside = [[-1.0, 4.0], [5.0, 12.0], [0.0, 1.0], [np.nan, 1.0], [5.0, np.nan]]
    assert pareto.hypervolume(outside, REFERENCE_2D, HEIGHT_ENERGY) == 0.0
    assert pareto.hypervolume([[3.0, 4.0]] + outside, REFERENCE_2D, HEIGHT_ENERGY) == 18.0
    assert pareto.hypervolume([], REFERENCE_2D, HEIGHT_ENERGY) == 0.0
    assert pareto.hypervolume(np.empty((0, 3)), [1.0, 1.0, 1.0], (MIN, MIN, MIN)) == 0.0
    # One objective: the distance from the best value to the reference.
    assert pareto.hypervolume([[2.0], [3.5]], [1.0], (MAX,)) == 2.5


def test_hypervolume_three_objectives_by_hand():
    # Maximise the first objective with reference 0; the other two are
    # minimised with reference 1. In minimisation form (negated first
    # column, reference (0, 1, 1)) the points are
    #   A = (-1, 0, .5): box 1 x 1 x .5    = .5
    #   B = (-.5, .5, 0): box .5 x .5 x 1  = .25
    #   C = (-.25, 0, 0): box .25 x 1 x 1  = .25
    # pairwise intersections (corner = componentwise max):
    #   A^B = (-.5, .5, .5): .5 x .5 x .5  = .125
    #   A^C = (-.25, 0, .5): .25 x 1 x .5  = .125
    #   B^C = (-.25, .5, 0): .25 x .5 x 1  = .125
    #   A^B^C = (-.25, .5, .5): .25 x .5 x .5 = .0625
    # union = .5 + .25 + .25 - 3 * .125 + .0625 = .6875
    points = [[1.0, 0.0, 0.5], [0.5, 0.5, 0.0], [0.25, 0.0, 0.0]]
    directions = (MAX, MIN, MIN)
    assert pareto.hypervolume(points, [0.0, 1.0, 1.0], directions) == pytest.approx(0.6875, abs=1e-15)
    assert pareto.hypervolume(points[:2], [0.0, 1.0, 1.0], directions) == pytest.approx(0.625, abs=1e-15)
    # A point beyond the reference in one objective (energy 1.5 > 1) adds nothing.
    assert pareto.hypervolume(points + [[2.0, 1.5, 0.0]], [0.0, 1.0, 1.0], directions) == pytest.approx(0.6875)


@pytest.mark.parametrize("seed", range(5))
def test_two_objective_sweep_matches_optuna(seed):
    from optuna._hypervolume import compute_hypervolume

    points, directions = random_points(seed, 400, 2, decimals=2)
    points = points * [3.0, 50.0]                      # metres and joules, different scales
    signs = np.array([-1.0 if d == MAX else 1.0 for d in directions])
    reference = np.where(signs < 0, 0.5, 45.0)         # some points fall outside the box
    losses, bound = points * signs, reference * signs
    inside = losses[(losses < bound).all(axis=1)]
    expected = compute_hypervolume(inside, bound, assume_pareto=False)
    assert expected > 0
    assert pareto.hypervolume(points, reference, directions) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_three_objective_hypervolume_matches_grid_brute_force(seed):
    points, directions = random_points(seed, 9, 3, decimals=2)
    signs = np.array([-1.0 if d == MAX else 1.0 for d in directions])
    reference = np.where(signs < 0, 0.1, 0.9)
    expected = brute_hypervolume(points * signs, reference * signs)
    assert expected > 0
    assert pareto.hypervolume(points, reference, directions) == pytest.approx(expected, rel=1e-12)


def test_two_objective_hypervolume_matches_grid_brute_force():
    points, directions = random_points(7, 30, 2, decimals=1)
    signs = np.array([-1.0 if d == MAX else 1.0 for d in directions])
    reference = np.where(signs < 0, 0.0, 1.0)
    expected = brute_hypervolume(points * signs, reference * signs)
    assert pareto.hypervolume(points, reference, directions) == pytest.approx(expected, rel=1e-12)


def test_unbounded_hypervolume_is_infinite():
    assert pareto.hypervolume([[3.0, 4.0]], [-np.inf, 10.0], HEIGHT_ENERGY) == math.inf
    assert pareto.hypervolume([[np.inf, 4.0]], REFERENCE_2D, HEIGHT_ENERGY) == math.inf
    # An infinite reference no point can beat: nothing dominates it.
    assert pareto.hypervolume([[3.0, 4.0]], [np.inf, 10.0], HEIGHT_ENERGY) == 0.0


# --- igd_plus -------------------------------------------------------------------

def test_igd_plus_by_hand():
    reference_front = [[0.0, 1.0], [1.0, 0.0]]
    # (1, 1) is 1 worse than (0, 1) in the first objective and 1 worse than
    # (1, 0) in the second: distances 1 and 1, mean 1.
    assert pareto.igd_plus([[1.0, 1.0]], reference_front, (MIN, MIN)) == 1.0
    assert pareto.igd_plus(reference_front, reference_front, (MIN, MIN)) == 0.0
    # Being better than a reference point is no distance: (0, 0) beats both.
    assert pareto.igd_plus([[0.0, 0.0]], reference_front, (MIN, MIN)) == 0.0
    # Two points: a1 = (.5, 1.5), a2 = (2, 0).
    #   z1 = (0, 1): a1 shortfall (.5, .5) -> sqrt(.5); a2 (2, 0) -> 2; nearest sqrt(.5)
    #   z2 = (1, 0): a1 shortfall (0, 1.5) -> 1.5;     a2 (1, 0) -> 1; nearest 1
    # mean = (sqrt(.5) + 1) / 2.
    approximation = [[0.5, 1.5], [2.0, 0.0]]
    expected = (math.sqrt(0.5) + 1.0) / 2.0
    assert pareto.igd_plus(approximation, reference_front, (MIN, MIN)) == pytest.approx(expected, abs=1e-15)
    # The same, maximised: negate every value.
    assert pareto.igd_plus(-np.array(approximation), -np.array(reference_front),
                           (MAX, MAX)) == pytest.approx(expected, abs=1e-15)
    # NaN rows are ignored; no points at all is infinitely far.
    assert pareto.igd_plus(approximation + [[np.nan, 0.0]], reference_front,
                           (MIN, MIN)) == pytest.approx(expected, abs=1e-15)
    assert pareto.igd_plus([], reference_front, (MIN, MIN)) == math.inf


def test_igd_plus_scaling():
    reference_front = [[0.0, 1.0], [2.0, 0.0]]
    # (2, 1): shortfalls (2, 0) from z1 and (0, 1) from z2: (2 + 1) / 2 = 1.5 unscaled.
    assert pareto.igd_plus([[2.0, 1.0]], reference_front, (MIN, MIN)) == 1.5
    # Dividing by the front's range (2, 1): shortfalls (1, 0) and (0, 1): mean 1.
    assert pareto.igd_plus([[2.0, 1.0]], reference_front, (MIN, MIN), scale=[2.0, 1.0]) == 1.0
    with pytest.raises(ValueError, match="scale"):
        pareto.igd_plus([[2.0, 1.0]], reference_front, (MIN, MIN), scale=[0.0, 1.0])


def test_igd_plus_chunking_matches_one_shot(monkeypatch):
    points, directions = random_points(3, 200, 2, decimals=3)
    reference_front, _ = random_points(4, 150, 2, decimals=3)
    whole = pareto.igd_plus(points, reference_front, directions)
    monkeypatch.setattr(pareto, "_IGD_CHUNK_ELEMENTS", 1000)   # 2 reference points per chunk
    assert pareto.igd_plus(points, reference_front, directions) == pytest.approx(whole, rel=1e-15)


# --- hypervolume_history ------------------------------------------------------------

@pytest.mark.parametrize("objectives", [2, 3])
def test_hypervolume_history_equals_prefix_hypervolumes(objectives):
    points, directions = random_points(11, 300 if objectives == 2 else 120, objectives, decimals=2)
    points[5] = np.nan
    signs = np.array([-1.0 if d == MAX else 1.0 for d in directions])
    reference = np.where(signs < 0, 0.2, 0.8)
    checkpoints = np.unique(np.geomspace(1, len(points), 25).astype(int))
    history = pareto.hypervolume_history(points, reference, directions, checkpoints)
    expected = [pareto.hypervolume(points[:count], reference, directions) for count in checkpoints]
    np.testing.assert_allclose(history, expected, rtol=1e-12, atol=0)
    assert (np.diff(history) >= 0).all() and history[-1] > 0


def test_hypervolume_history_by_hand():
    # Evaluation order: (1 m, 3 J) -> 7; + (3 m, 4 J) -> 3*6 + 1*7 - 1*6 = 19;
    # + outside (-1 m) -> 19; + (1 m, 1 J) and (2 m, 2 J) -> the 23 of the staircase.
    points = [[1.0, 3.0], [3.0, 4.0], [-1.0, 0.0], [1.0, 1.0], [2.0, 2.0]]
    history = pareto.hypervolume_history(points, REFERENCE_2D, HEIGHT_ENERGY, [1, 2, 3, 3, 5])
    assert history.tolist() == [7.0, 19.0, 19.0, 19.0, 23.0]
    assert pareto.hypervolume_history(points, REFERENCE_2D, HEIGHT_ENERGY, []).tolist() == []
    for bad in ([0, 2], [2, 6], [3, 2], [1.5]):
        with pytest.raises(ValueError, match="checkpoints"):
            pareto.hypervolume_history(points, REFERENCE_2D, HEIGHT_ENERGY, bad)


# --- front_metrics -------------------------------------------------------------------

def test_front_metrics_by_hand():
    reference_front = [[3.0, 4.0], [1.0, 1.0], [2.0, 2.0]]     # HV 23 (see above)
    points = [[3.0, 4.0], [1.0, 1.0], [1.0, 3.0]]              # (1, 3) dominated: front HV 21
    metrics = pareto.front_metrics(points, reference_front, REFERENCE_2D, HEIGHT_ENERGY)
    # IGD+ scaled by the reference front's range: 2 m (1..3) and 3 J (1..4).
    # (3, 4) and (1, 1) are matched exactly (0). For (2 m, 2 J):
    #   from (3 m, 4 J): 1 m taller (no shortfall), 2 J more -> 2/3
    #   from (1 m, 1 J): 1 m lower -> 1/2, 1 J less (no shortfall) -> 1/2
    # nearest 1/2; mean over the three = (0 + 0 + 1/2) / 3 = 1/6.
    assert metrics == pareto.FrontMetrics(
        hypervolume=21.0, hypervolume_regret=2.0, relative_hypervolume_regret=pytest.approx(2.0 / 23.0),
        igd_plus=pytest.approx(1.0 / 6.0), points=2)
    with pytest.raises(AttributeError):
        metrics.points = 3  # frozen


def test_front_metrics_beating_the_reference_and_degenerate_cases():
    # A run better than the reference front: negative regret, left to the caller.
    better = pareto.front_metrics([[4.0, 1.0]], [[3.0, 4.0]], REFERENCE_2D, HEIGHT_ENERGY)
    assert (better.hypervolume, better.hypervolume_regret) == (36.0, 18.0 - 36.0)
    assert better.relative_hypervolume_regret == -1.0 and better.igd_plus == 0.0
    # One reference point: ranges 0, so scale 1; (2 m, 5 J) is 1 m and 1 J short: sqrt(2).
    single = pareto.front_metrics([[2.0, 5.0]], [[3.0, 4.0]], REFERENCE_2D, HEIGHT_ENERGY)
    assert single.igd_plus == pytest.approx(math.sqrt(2.0))
    # A reference front outside the box has HV 0: relative regret undefined.
    empty_box = pareto.front_metrics([[2.0, 5.0]], [[-1.0, 4.0]], REFERENCE_2D, HEIGHT_ENERGY)
    # The run's (2 m, 5 J) spans 2 x 5 = 10: regret 0 - 10.
    assert empty_box.hypervolume_regret == -10.0 and math.isnan(empty_box.relative_hypervolume_regret)
    # No points: nothing achieved.
    nothing = pareto.front_metrics([], [[3.0, 4.0]], REFERENCE_2D, HEIGHT_ENERGY)
    assert (nothing.hypervolume, nothing.relative_hypervolume_regret, nothing.igd_plus, nothing.points) == (
        0.0, 1.0, math.inf, 0)


# --- pymoo cross-check (skipped when pymoo is not installed) -------------------------------

def test_hypervolume_and_igd_plus_agree_with_pymoo():
    pytest.importorskip("pymoo")
    from pymoo.indicators.hv import HV
    from pymoo.indicators.igd_plus import IGDPlus

    for seed, objectives in [(0, 2), (1, 2), (2, 3), (3, 3), (4, 4)]:
        rng = np.random.default_rng(seed)
        losses = rng.random((60, objectives))
        reference = np.full(objectives, 0.9)
        reference_front = rng.random((40, objectives)) * 0.5
        directions = (MIN,) * objectives
        assert pareto.hypervolume(losses, reference, directions) == pytest.approx(
            HV(ref_point=reference)(losses), rel=1e-12)
        assert pareto.igd_plus(losses, reference_front, directions) == pytest.approx(
            IGDPlus(reference_front)(losses), rel=1e-12)
        # Maximising is the same question asked of the negated values.
        assert pareto.hypervolume(-losses, -reference, (MAX,) * objectives) == pytest.approx(
            HV(ref_point=reference)(losses), rel=1e-12)
