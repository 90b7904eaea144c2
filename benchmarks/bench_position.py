"""Position GA benchmark: time to reach 2% of PI's train RMSE, and our GA against PyGAD 3.9.

Run: ``.venv/bin/python benchmarks/bench_position.py``. Single-threaded BLAS (one core). Data: 50
calibration points from the synthetic pinhole camera (0.5 px, 1 mm depth noise), the paper's
40-point training split. Writes benchmarks/results/position.json and prints a table.

PyGAD gets the same problem our GA sees (the same scaled genes, the same Table 1 fitness 3, the
same population, mating pool, elitism, generations and init range) with its own operators
(steady-state selection, single-point crossover, random mutation): once calling the fitness per
solution (PyGAD's usual use) and once with the whole population per call (fitness_batch_size).
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from graspcycle.trainers.position.fitness import Fitness, ScaledProblem  # noqa: E402
from graspcycle.trainers.position.ga import GASettings, run_ga  # noqa: E402
from graspcycle.trainers.position.models import fit_pi, rmse  # noqa: E402
from graspcycle.trainers.position.synthetic import calibration_points  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "position.json"
SEEDS = range(10)
FITNESS = 3


def _data():
    I, R = calibration_points(50, noise_px=0.5, noise_depth=0.001, seed=0)
    return I[:40], R[:40]


def time_to_bound(I, R, settings: GASettings, fid: int) -> dict:
    """Seconds (and generations) for our GA's best train RMSE to reach 1.02 x PI's."""
    pi = rmse(R, I @ fit_pi(I, R).T)
    bound = 1.02 * pi
    times, gens, reached = [], [], 0
    for seed in SEEDS:
        problem = ScaledProblem.from_points(I, R)

        def stop(genes, _fit, problem=problem):
            return rmse(R, I @ problem.to_matrix(genes).T) <= bound

        t0 = time.perf_counter()
        res = run_ga(Fitness(fid, problem), problem, settings, np.random.default_rng(seed), stop)
        times.append(time.perf_counter() - t0)
        gens.append(res.generations)
        reached += rmse(R, I @ res.matrix.T) <= bound
    return {
        "fitness": fid,
        "pi_train_rmse": pi,
        "bound": bound,
        "runs": len(times),
        "reached": int(reached),
        "seconds_median": statistics.median(times),
        "seconds_max": max(times),
        "generations_median": statistics.median(gens),
        "generations_max": max(gens),
    }


def versus_pygad(I, R, settings: GASettings, fid: int) -> dict:
    import pygad

    problem = ScaledProblem.from_points(I, R)
    fitness = Fitness(fid, problem)
    pi = rmse(R, I @ fit_pi(I, R).T)
    rows = {"ours": [], "pygad": [], "pygad_batch": []}
    for seed in SEEDS:
        t0 = time.perf_counter()
        res = run_ga(fitness, problem, settings, np.random.default_rng(seed))
        rows["ours"].append((time.perf_counter() - t0, rmse(R, I @ res.matrix.T)))
        for key, batch in (("pygad", None), ("pygad_batch", settings.population)):
            if batch is None:

                def fit_func(_ga, sol, _idx):
                    return -float(fitness(sol[None])[0])
            else:

                def fit_func(_ga, sols, _idx):
                    return (-fitness(np.asarray(sols))).tolist()

            ga = pygad.GA(
                num_generations=settings.generations,
                num_parents_mating=settings.mating_pool,
                sol_per_pop=settings.population,
                num_genes=9,
                fitness_func=fit_func,
                fitness_batch_size=batch,
                init_range_low=-settings.init_range,
                init_range_high=settings.init_range,
                keep_elitism=settings.elitism,
                random_seed=seed,
                suppress_warnings=True,
            )
            t0 = time.perf_counter()
            ga.run()
            dt = time.perf_counter() - t0
            sol, _, _ = ga.best_solution(pop_fitness=ga.last_generation_fitness)
            rows[key].append((dt, rmse(R, I @ problem.to_matrix(np.asarray(sol)).T)))
    out = {
        "fitness": fid,
        "population": settings.population,
        "generations": settings.generations,
        "pi_train_rmse": pi,
    }
    for key, vals in rows.items():
        t = [v[0] for v in vals]
        e = [v[1] for v in vals]
        out[key] = {
            "seconds_median": statistics.median(t),
            "train_rmse_median": statistics.median(e),
            "train_rmse_max": max(e),
            "rmse_over_pi_median": statistics.median(e) / pi,
        }
    for key in ("pygad", "pygad_batch"):
        out[f"{key}_time_ratio"] = out[key]["seconds_median"] / out["ours"]["seconds_median"]
        out[f"{key}_rmse_ratio"] = out[key]["train_rmse_median"] / out["ours"]["train_rmse_median"]
    return out


def main() -> dict:
    I, R = _data()
    settings = GASettings()
    result = {
        "data": "50 synthetic pinhole points (0.5 px, 1 mm noise), 40-point train split",
        "threads": 1,
        "settings": settings.__dict__,
        "time_to_2pct": [time_to_bound(I, R, settings, fid) for fid in (3, 1)],
        "vs_pygad": versus_pygad(I, R, settings, FITNESS),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    tmp = OUT.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    os.replace(tmp, OUT)

    print(f"GA time to 1.02 x PI train RMSE ({len(SEEDS)} seeds, one core)")
    print(f"{'fitness':>8} {'reached':>8} {'median s':>9} {'max s':>8} {'gens med':>9} {'max':>5}")
    for r in result["time_to_2pct"]:
        print(
            f"{r['fitness']:>8} {r['reached']:>5}/{r['runs']:<2} {r['seconds_median']:>9.4f} "
            f"{r['seconds_max']:>8.4f} {r['generations_median']:>9.0f} {r['generations_max']:>5}"
        )
    v = result["vs_pygad"]
    print(
        f"\nOurs vs PyGAD, fitness {v['fitness']}, population {v['population']} x "
        f"{v['generations']} generations (medians over {len(SEEDS)} seeds; "
        f"PI {v['pi_train_rmse']:.5f} m)"
    )
    print(f"{'':>12} {'seconds':>9} {'train RMSE':>11} {'/ PI':>7}")
    for key in ("ours", "pygad", "pygad_batch"):
        r = v[key]
        print(
            f"{key:>12} {r['seconds_median']:>9.4f} {r['train_rmse_median']:>11.5f} "
            f"{r['rmse_over_pi_median']:>7.4f}"
        )
    for key in ("pygad", "pygad_batch"):
        print(
            f"{key}/ours: time x{v[f'{key}_time_ratio']:.1f}, "
            f"train RMSE x{v[f'{key}_rmse_ratio']:.3f}"
        )
    print(f"\nwrote {OUT}")
    return result


if __name__ == "__main__":
    main()
