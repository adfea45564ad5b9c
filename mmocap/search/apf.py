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

from mmocap.config import ApfConfig
from mmocap.search.stage import Subspace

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
    """The annealed particle filter: see :class:`mmocap.search.base.StageOptimizer`.

    Parameters
    ----------
    options : ApfConfig
        ``tracker.apf``: ``layers``, the annealing layers (fewer where the budget holds fewer
        than ``layers`` populations, so that every layer has at least ``problem.population``
        particles: :func:`layer_sizes`), and ``survival``, the survival rate alpha of every layer
        and the factor by which the diffusion's covariance shrinks from one layer to the next.
    """

    def __init__(self, options: ApfConfig):
        self.layers, self.survival = options.layers, options.survival

    def start(self, space: Subspace, rng: np.random.Generator) -> AnnealingLayers:
        return AnnealingLayers(self, space, rng)


class AnnealingLayers:
    """One stage's layers (:func:`layer_sizes` of its budget): each ``ask`` after the first
    proposes the next layer, resampled by the weights of the layer told last and diffused."""

    def __init__(self, apf: Apf, space: Subspace, rng: np.random.Generator):
        self.apf, self.space, self.rng = apf, space, rng
        self.sizes = layer_sizes(space.problem.evaluations, space.problem.population, apf.layers)
        self.layer = -1  # the layer last asked for
        self.x = space.around_start(self.sizes[0], rng)
        self.weights: np.ndarray | None = None  # of the layer told last

    def ask(self) -> np.ndarray:
        self.layer += 1
        if self.layer == 0:
            return self.x
        following = self.sizes[self.layer]
        cumulative = np.cumsum(self.weights)
        cumulative[-1] = 1.0  # rounding must not leave the last particle unreachable
        picks = np.searchsorted(cumulative, (self.rng.random() + np.arange(following)) / following)
        scale = self.apf.survival ** (self.layer / 2)  # covariance sigma^2 * survival^layer
        self.x = self.x[picks] + scale * self.space.sigma * self.rng.standard_normal((following, self.x.shape[1]))
        np.clip(self.x, self.space.lower, self.space.upper, out=self.x)
        return self.x

    def tell(self, values: np.ndarray) -> None:
        self.weights = annealing_weights(values, self.apf.survival)
