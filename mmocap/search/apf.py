"""The annealed particle filter as a stage optimiser (Deutscher & Reid 2005, "Articulated body
motion capture by stochastic search", Int. J. Comput. Vis. 61(2); Deutscher, Blake & Reid 2000).

A stage's budget is spent in annealing layers. The first layer's particles are the start and
draws around it with the step sizes; each layer's particles are evaluated and weighted by
``exp(-beta_m * fitness)``, with ``beta_m`` chosen so that the layer's survival rate (effective
sample size over particles) is ``survival``; the next layer resamples them by weight
(systematic resampling) and diffuses them with Gaussian noise whose covariance is the step sizes'
times ``survival ** m``, so the search narrows layer by layer. Diffused particles are clipped
into the bounds.
"""

from __future__ import annotations

import numpy as np

from mmocap.search.base import StageOutcome, StageProblem
from mmocap.search.population import Subspace

# log10 of the candidate values of beta * (fitness range): one vectorised pass over this grid,
# then interpolation between its two points around the survival rate, instead of a bisection
# of dozens of small NumPy calls.
_LOG_BETAS = np.linspace(-3.0, 5.0, 97)


def layer_sizes(evaluations: int, population: int, layers: int) -> list[int]:
    """Particles per layer: ``min(layers, evaluations // population)`` layers (at least one), the
    budget split evenly over them, the first ``evaluations % layers`` one particle larger; they add
    up to ``evaluations`` and none is below ``population``."""
    count = max(1, min(layers, evaluations // population))
    return [evaluations // count + (m < evaluations % count) for m in range(count)]


def annealing_weights(values: np.ndarray, survival: float) -> np.ndarray:
    """Normalised weights ``exp(-beta f) / sum`` of fitness values ``(n,) float64`` with ``beta``
    chosen so that ``(sum w)^2 / (n sum w^2)`` is ``survival`` (as near as the grid and ties allow).

    Returns
    -------
    (n,) float64
        Non-negative, summing to 1; uniform when every value is the same.
    """
    spread = values - values.min()
    span = spread.max()
    if not span > 0:
        return np.full(len(values), 1.0 / len(values))
    scaled = spread / span  # in [0, 1], so beta's scale does not depend on the fitness's
    weights = np.exp(-np.power(10.0, _LOG_BETAS)[:, None] * scaled)  # (B, n)
    rates = weights.sum(axis=1) ** 2 / (len(values) * (weights**2).sum(axis=1))  # falling in beta
    k = int(np.searchsorted(-rates, -survival))  # first grid beta whose rate is at most the target
    if k == 0:
        chosen = weights[0]
    elif k == len(rates):
        chosen = weights[-1]  # ties at the minimum keep the rate above the target
    else:
        a = (rates[k - 1] - survival) / (rates[k - 1] - rates[k])
        log_beta = _LOG_BETAS[k - 1] + a * (_LOG_BETAS[k] - _LOG_BETAS[k - 1])
        chosen = np.exp(-(10.0**log_beta) * scaled)
    return chosen / chosen.sum()


class Apf:
    """The annealed particle filter on one stage: see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    layers : int
        Annealing layers (10); fewer where the budget holds fewer than ``layers`` populations,
        so that every layer has at least ``problem.population`` particles (:func:`layer_sizes`).
    survival : float
        The survival rate alpha of every layer (0.5), and the factor by which the diffusion's
        covariance shrinks from one layer to the next.
    """

    def __init__(self, layers: int = 10, survival: float = 0.5):
        self.layers, self.survival = int(layers), float(survival)

    def run(self, problem: StageProblem, rng: np.random.Generator) -> StageOutcome:
        space = Subspace(problem)
        sizes = layer_sizes(problem.evaluations, problem.population, self.layers)
        x = space.around_start(sizes[0], rng)
        for m, following in enumerate(sizes[1:]):
            weights = annealing_weights(space.evaluate(x), self.survival)
            cumulative = np.cumsum(weights)
            cumulative[-1] = 1.0  # rounding must not leave the last particle unreachable
            picks = np.searchsorted(cumulative, (rng.random() + np.arange(following)) / following)
            scale = self.survival ** ((m + 1) / 2)  # covariance sigma^2 * survival^(m + 1)
            x = x[picks] + scale * space.sigma * rng.standard_normal((following, x.shape[1]))
            np.clip(x, space.lower, space.upper, out=x)
        space.evaluate(x)  # the last layer
        return space.outcome()
