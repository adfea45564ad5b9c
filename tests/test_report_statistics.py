"""Friedman ranks and test, Pareto fronts and the recommendation, by hand and on the paper's own tables."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from mmocap.report import friedman_ranks, pareto_front, recommend


def test_friedman_ranks_and_statistic_by_hand():
    # 4 blocks x 3 treatments, one block with a tie (B3: a and b share ranks 2 and 3 -> 2.5 each).
    table = pd.DataFrame(
        {"a": [1.0, 1.0, 2.0, 1.0], "b": [2.0, 3.0, 2.0, 2.0], "c": [3.0, 2.0, 1.0, 3.0]},
        index=["B1", "B2", "B3", "B4"],
    )
    ranks, statistic, pvalue = friedman_ranks(table)
    # rank sums a: 1+1+2.5+1 = 5.5, b: 2+3+2.5+2 = 9.5, c: 3+2+1+3 = 9
    assert ranks.to_dict() == {"a": 1.375, "b": 2.375, "c": 2.25}
    # chi2 = 12 / (n k (k+1)) * sum R^2 - 3 n (k+1) = 0.25 * 201.5 - 48 = 2.375, tie-corrected by
    # 1 - sum(t^3 - t) / (n (k^3 - k)) = 1 - 6 / 96 = 0.9375; df = 2, so p = exp(-chi2 / 2).
    assert statistic == pytest.approx(2.375 / 0.9375)
    assert pvalue == pytest.approx(math.exp(-2.375 / 0.9375 / 2))


# The paper's Table 3 (errors in m; columns 27393, 20544, 13695 vertices x 500, 1500, 3000, 5000
# evaluations), its ranks and Table 1's "CPU threads+SSE" frame times (ms), from the one file that
# holds the paper's numbers.
PAPER = yaml.safe_load((Path(__file__).resolve().parent.parent / "results" / "paper" / "paper_numbers.yaml").read_text())
PAPER_TABLE3 = list(PAPER["table3"]["errors_m"].values())
PAPER_RANKS = PAPER["table3"]["friedman_ranks"]
PAPER_TIMES = [row["frame"][PAPER["table1"]["strategies"].index("CPU threads+SSE")] for row in PAPER["table1"]["rows"]]


def test_paper_table3_ranks_and_recommended_configuration():
    columns = [f"ev{e} v{v}" for v in (27393, 20544, 13695) for e in (500, 1500, 3000, 5000)]
    errors = pd.DataFrame(PAPER_TABLE3, columns=columns)
    ranks, statistic, pvalue = friedman_ranks(errors)
    # The printed table is rounded to 0.1 mm, which makes three ties the paper's full-precision
    # errors did not have (s1 walking, s3 gestures twice); each shifts two ranks by 1/12.
    assert ranks.to_numpy() == pytest.approx(PAPER_RANKS, abs=0.09)
    untied = [0, 1, 2, 4, 8, 11]
    assert ranks.to_numpy()[untied] == pytest.approx(np.array(PAPER_RANKS)[untied], abs=0.005)
    assert statistic > 40 and pvalue < 1e-4
    time_ranks, _, _ = friedman_ranks(pd.DataFrame([PAPER_TIMES] * 6, columns=columns))
    points = np.c_[time_ranks, ranks]
    # the paper's recommendation from Fig. 4: 1500 evaluations, 27393 vertices
    assert columns[recommend(points, pareto_front(points))] == "ev1500 v27393"


def test_friedman_needs_three_treatments_and_two_blocks():
    ranks, statistic, pvalue = friedman_ranks(pd.DataFrame({"a": [1.0, 2.0], "b": [2.0, 1.0]}))
    assert ranks.tolist() == [1.5, 1.5] and math.isnan(statistic) and math.isnan(pvalue)
    ranks, statistic, _ = friedman_ranks(pd.DataFrame({"a": [3.0], "b": [1.0], "c": [2.0]}))
    assert ranks.tolist() == [3.0, 1.0, 2.0] and math.isnan(statistic)
    with pytest.raises(ValueError):
        friedman_ranks(pd.DataFrame({"a": [1.0, np.nan], "b": [2.0, 1.0], "c": [3.0, 3.0]}))


def test_pareto_front_and_recommendation_on_a_hand_made_set():
    points = np.array(
        [
            [1.0, 10.0],  # 0 front: fastest
            [2.0, 6.0],  # 1 front
            [3.0, 6.0],  # 2 dominated by 1 (equal error, slower)
            [4.0, 2.0],  # 3 front
            [5.0, 5.0],  # 4 dominated by 3
            [9.0, 1.0],  # 5 front: most accurate
            [2.0, 6.0],  # 6 equal to 1: neither dominates the other
        ]
    )
    front = pareto_front(points)
    assert front == [0, 1, 6, 3, 5]  # sorted by time, then error: linked as a front
    # scaled to [0, 1]: 0 -> (0, 1), 1 -> (0.125, 0.556), 3 -> (0.375, 0.111), 5 -> (1, 0)
    assert recommend(points, front) == 3
    assert recommend(np.array([[1.0, 1.0], [1.0, 1.0]]), [0, 1]) == 0


@pytest.mark.parametrize("order", [[0, 1, 2, 3], [3, 2, 1, 0], [2, 1, 0, 3]])
def test_a_tie_for_the_recommendation_goes_to_the_faster_configuration(order):
    # Times 100..110 ms and errors 20..30 mm scale to (0, 1), (0.3, 0.4), (0.4, 0.3), (1, 0): the
    # middle two are both 0.5 from utopia, exactly (the same floats, swapped). The rule gives the
    # tie to the faster one, 103 ms, in whatever order the front lists them.
    points = np.array([[100.0, 30.0], [103.0, 24.0], [104.0, 23.0], [110.0, 20.0]])
    assert pareto_front(points) == [0, 1, 2, 3]
    assert recommend(points, order) == 1


def test_the_recommendation_is_the_euclidean_nearest_to_utopia():
    # Scaled: (0, 1), (0.1, 0.8), (0.5, 0.45), (1, 0). Euclidean distances 1, 0.806, 0.673, 1:
    # the third. (The L1 distance would pick the second: 0.9 < 0.95.)
    points = np.array([[100.0, 30.0], [101.0, 28.0], [105.0, 24.5], [110.0, 20.0]])
    assert recommend(points, pareto_front(points)) == 2
