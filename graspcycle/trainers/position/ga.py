"""The paper's GA (Algorithm 1) for the 3 x 3 mapping, vectorised over the population.

Each chromosome is the 9 genes of the mapping matrix, flattened row by row (Fig. 5), but of the
*scaled* matrix ``G`` of :class:`~graspcycle.trainers.position.fitness.ScaledProblem` (``M =
diag(t) G diag(1/s)``): pixels, metres and depth then share one scale and a gene step means the
same in every column. (A GA over raw genes mixes coefficients of ~1e-3 m/px with ~1 m/m and ends
tens of centimetres off.)

One generation, as in Algorithm 1: evaluate the population's fitness; select the mating pool (the
``mating_pool`` fittest, the paper's ``select_mating_pool``); make ``population - elitism``
offspring by crossover of random pairs from the pool; mutate them; the next population is the
``elitism`` best parents followed by the offspring (Algorithm 1 keeps the whole pool:
``elitism = mating_pool``). Beyond the paper:

- part of the first population (``seed_fraction``) is seeded with exact solutions on random
  triples of training points, ``M = R_3 I_3^-1`` (square, so a true inverse), the rest drawn
  uniformly in ``[-init_range, init_range]`` per gene;
- adaptive mutation (default): an offspring is mutated with probability ``mutation_rate`` by a
  Gaussian step whose covariance is ``mutation_scale^2`` times the mating pool's covariance, so
  the step shrinks as the population converges and follows the shape of the fitness valley (the
  least-squares fitnesses 1, 2, 5, 6 are ill-conditioned in gene space; per-gene steps stall on
  them). Without ``adaptive``, each gene is mutated with probability ``mutation_rate`` by a fixed
  Gaussian step of ``mutation_scale`` (the paper's / PyGAD's kind of mutation);
- crossover "blend" (BLX-alpha, alpha = 0.5) suits real genes; "single_point" (the paper's and
  PyGAD's default) and "uniform" are there too.

Nothing here loops over individuals in Python: every step is an array operation on (P, 9).
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from graspcycle.trainers.position.fitness import Fitness, ScaledProblem

CROSSOVERS = ("blend", "single_point", "uniform")


@dataclass
class GASettings:
    population: int = 48
    generations: int = 250
    mating_pool: int = 24
    elitism: int = 4
    crossover: str = "blend"
    mutation_rate: float = 0.5
    mutation_scale: float = 1.0
    adaptive: bool = True
    seed_fraction: float = 0.5
    init_range: float = 2.0


@dataclass
class GAResult:
    genes: np.ndarray  # best chromosome (9,), scaled space
    matrix: np.ndarray  # raw 3 x 3 M
    fitness: float  # best fitness (scaled units)
    generations: int  # generations run
    history: list[float] = field(default_factory=list)  # best fitness after each generation


def triple_seeds(problem: ScaledProblem, count: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``count`` chromosomes ``Rs_3 Is_3^-1`` from random well-conditioned point triples."""
    n = problem.Is.shape[1]
    if count <= 0 or n < 3:
        return np.empty((0, 9))
    idx = np.argsort(rng.random((2 * count, n)), axis=1)[:, :3]  # 2x extra, drop bad triples
    Is3 = problem.Is[:, idx].transpose(1, 0, 2)  # (k, 3, 3), columns are points
    Rs3 = problem.Rs[:, idx].transpose(1, 0, 2)
    cond = np.linalg.cond(Is3)
    good = np.isfinite(cond) & (cond < 1e6)
    if not np.any(good):
        return np.empty((0, 9))
    G = np.linalg.solve(Is3[good].transpose(0, 2, 1), Rs3[good].transpose(0, 2, 1))
    G = G.transpose(0, 2, 1).reshape(-1, 9)  # G Is3 = Rs3  <=>  Is3^T G^T = Rs3^T
    c = cond[good]
    finite = np.all(np.isfinite(G), axis=1)
    G, c = G[finite], c[finite]
    return G[np.argsort(c)[:count]]


def _crossover(kind: str, a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if kind == "blend":
        w = rng.uniform(-0.5, 1.5, size=a.shape)
        return a + w * (b - a)
    if kind == "uniform":
        return np.where(rng.random(a.shape) < 0.5, a, b)
    point = rng.integers(1, a.shape[1], size=(a.shape[0], 1))
    return np.where(np.arange(a.shape[1])[None, :] < point, a, b)


def run_ga(
    fitness: Callable[[np.ndarray], np.ndarray],
    problem: ScaledProblem,
    settings: GASettings,
    rng: np.random.Generator,
    stop: Callable[[np.ndarray, float], bool] | None = None,
) -> GAResult:
    """Algorithm 1 on ``fitness`` (lower is better). ``stop(best_genes, best_fitness)`` may end it
    early (used by the benchmark to time the GA to a target)."""
    st = settings
    P, pool, elit = st.population, st.mating_pool, st.elitism
    n_seed = int(round(st.seed_fraction * P))
    seeds = triple_seeds(problem, n_seed, rng)
    pop = np.vstack([seeds, rng.uniform(-st.init_range, st.init_range, (P - len(seeds), 9))])
    fit = fitness(pop)
    n_off = P - elit
    history: list[float] = []
    g = 0
    for g in range(1, st.generations + 1):  # noqa: B007 - g is reported after the loop
        order = np.argsort(fit)
        parents, pfit = pop[order[:pool]], fit[order[:pool]]
        ia = rng.integers(0, pool, n_off)
        ib = (ia + rng.integers(1, pool, n_off)) % pool if pool > 1 else ia
        child = _crossover(st.crossover, parents[ia], parents[ib], rng)
        z = rng.standard_normal(child.shape)
        if st.adaptive:
            w, V = np.linalg.eigh(np.cov(parents, rowvar=False))
            floor = 1e-24 * (1.0 + float(parents[0] @ parents[0]))
            step = st.mutation_scale * z @ (V * np.sqrt(np.maximum(w, floor))).T
            mask = rng.random((n_off, 1)) < st.mutation_rate
        else:
            step = st.mutation_scale * z
            mask = rng.random(child.shape) < st.mutation_rate
        child = child + mask * step
        pop = np.vstack([parents[:elit], child])
        fit = np.concatenate([pfit[:elit], fitness(child)])
        best = int(np.argmin(fit))
        history.append(float(fit[best]))
        if stop is not None and stop(pop[best], float(fit[best])):
            break
    best = int(np.argmin(fit))
    return GAResult(
        genes=pop[best].copy(),
        matrix=problem.to_matrix(pop[best]),
        fitness=float(fit[best]),
        generations=g,
        history=history,
    )


def fit_ga(
    I: np.ndarray,
    R: np.ndarray,
    fitness_id: int,
    settings: GASettings,
    rng: np.random.Generator,
    stop: Callable[[np.ndarray, float], bool] | None = None,
) -> GAResult:
    """GA fit of the 3 x 3 M for (n, 3) image points I and robot points R with Table 1 fitness."""
    problem = ScaledProblem.from_points(I, R)
    return run_ga(Fitness(fitness_id, problem), problem, settings, rng, stop=stop)
