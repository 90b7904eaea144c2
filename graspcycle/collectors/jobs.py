"""Batch collection jobs: many workers, each with its own scene, writing crash-safe chunks.

``collect(config)`` splits the attempt indices that are still missing into contiguous blocks, one
per worker, runs the workers (in this process, in local processes, or as Ray tasks), and merges
the committed chunks into the dataset at ``config.out`` with LeRobot's aggregate tools.

Attempt ``i`` takes its object and pose from (seed, i) (placement "every_attempt"), so the
dataset does not depend on how many workers ran it, on which executor, or on how often the job
was killed and resumed. The job folder ``<out>.collect/`` holds the lock and the chunks until the
merge succeeds.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import queue as queue_module
import shutil
import signal
import time
from pathlib import Path
from typing import Literal

from graspcycle.config import json_hash, to_dict
from graspcycle.errors import GraspcycleError
from graspcycle.progress import attempt_progress


@dataclasses.dataclass
class CollectConfig:
    out: str = "runs/attempts"
    attempts: int = 100
    policy: str = "random"  # random | oracle | pca | model:DIR
    n_actions: int = 12
    epsilon: float = 0.0
    workers: int = 1
    executor: Literal["local", "ray"] = "local"
    ray_address: str | None = None
    position: str | None = None  # a position model file; None: the simulator's true position
    objects: str | None = None  # an object catalog; None: configs/objects/train.yaml
    seed: int = 0
    camera: tuple[int, int] = (320, 240)
    detector: str = "segmentation"
    placement: Literal["every_attempt", "on_success"] = "every_attempt"
    log_scene: bool = False
    chunk_size: int = 32
    device: str = "cpu"  # for model policies
    resume: bool = False  # continue the job at ``out`` instead of refusing an existing one

    def __post_init__(self):
        if self.attempts < 1:
            raise GraspcycleError(f"attempts must be at least 1, got {self.attempts}")
        if self.workers < 1:
            raise GraspcycleError(f"workers must be at least 1, got {self.workers}")
        if self.executor not in ("local", "ray"):
            raise GraspcycleError(f"unknown executor {self.executor!r}; use local or ray")
        if self.placement == "on_success" and self.workers > 1:
            raise GraspcycleError("placement on_success keeps one object history per scene; "
                                  "use one worker")
        if not 0.0 <= self.epsilon <= 1.0:
            raise GraspcycleError(f"epsilon must lie in [0, 1], got {self.epsilon}")


@dataclasses.dataclass
class CollectResult:
    path: Path
    attempts: int
    successes: int
    collected_now: int
    seconds: float

    @property
    def success_rate(self) -> float:
        return self.successes / max(self.attempts, 1)


@dataclasses.dataclass
class WorkerTask:
    worker_id: int
    indices: list[int]
    config: CollectConfig
    job_dir: str


def job_dir_for(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".collect")


def collect(config: CollectConfig, progress: bool = True) -> CollectResult:
    """Run (or resume) a collection job and return the merged dataset's path and counts."""
    from graspcycle.datasets.chunks import JobLock, chunk_attempt_indices, finished_chunks

    out, job_dir = Path(config.out), job_dir_for(config.out)
    if (out.exists() or job_dir.exists()) and not config.resume:
        raise GraspcycleError(f"{out} already exists (or a job for it was started); "
                              "pass --resume to continue it")
    start = time.perf_counter()
    with JobLock(job_dir):
        meta = _job_meta(config)
        _check_same_job(out, job_dir, meta)
        done = _indices_in(out) | {i for c in finished_chunks(job_dir)
                                   for i in chunk_attempt_indices(c)}
        missing = [i for i in range(config.attempts) if i not in done]
        collected = run_workers(config, missing, job_dir, meta, progress)
        result_path = _merge(out, job_dir, meta) if missing or not out.exists() else out
    shutil.rmtree(job_dir, ignore_errors=True)
    from graspcycle.datasets.versions import dataset_counts

    counts = dataset_counts(result_path)
    return CollectResult(result_path, counts["frames"], counts["successes"], collected,
                         time.perf_counter() - start)


def _job_meta(config: CollectConfig) -> dict:
    from graspcycle.collectors.camera import Camera, CameraConfig
    from graspcycle.collectors.catalog import load_catalog
    from graspcycle.datasets.meta import make_meta

    catalog = load_catalog(_objects_path(config))
    width, height = config.camera
    camera = Camera(CameraConfig(width=width, height=height))  # geometry only, no scene
    # The settings that decide what is collected; not how (workers, executor, out).
    identity = {k: v for k, v in to_dict(config).items()
                if k not in ("out", "attempts", "workers", "executor", "ray_address", "device",
                             "resume", "chunk_size")}
    return make_meta(
        config.n_actions, camera=camera.describe(), objects=catalog.to_dict(),
        behaviour_policy=_policy_label(config), seed=config.seed,
        config_hash=json_hash(identity), collect=identity, placement=config.placement,
        position_model=config.position,
    )


def _policy_label(config: CollectConfig) -> str:
    return config.policy if config.epsilon == 0 else f"{config.policy}+eps{config.epsilon:g}"


def _objects_path(config: CollectConfig) -> Path:
    from graspcycle.collectors.env import DEFAULT_CATALOG

    return Path(config.objects) if config.objects else DEFAULT_CATALOG


def _check_same_job(out: Path, job_dir: Path, meta: dict) -> None:
    """Resuming with other settings would mix two datasets: refuse it."""
    from graspcycle.datasets.chunks import read_job_meta, write_job_meta
    from graspcycle.datasets.meta import read_meta

    previous = read_job_meta(job_dir) or (read_meta(out) if out.exists() else None)
    if previous is not None and previous.get("config_hash") != meta["config_hash"]:
        raise GraspcycleError(f"{out} was collected with other settings (config hash "
                              f"{previous.get('config_hash')} != {meta['config_hash']}); "
                              "resume with the same policy, actions, seed, objects and camera")
    if previous is not None and out.exists():
        meta["versions"] = previous.get("versions", [])
    write_job_meta(job_dir, meta)


def _indices_in(out: Path) -> set[int]:
    from graspcycle.datasets.chunks import chunk_attempt_indices

    return set(chunk_attempt_indices(out)) if out.exists() else set()


def _merge(out: Path, job_dir: Path, meta: dict) -> Path:
    """Aggregate the existing dataset (if any) and the new chunks, then swap it into place."""
    from graspcycle.datasets.chunks import finished_chunks
    from graspcycle.datasets.tools import aggregate_validated

    sources = finished_chunks(job_dir)
    if out.exists():
        sources = [out, *sources]
    merged = job_dir / "merged"
    shutil.rmtree(merged, ignore_errors=True)
    aggregate_validated(sources, merged, meta, concatenate_data=False)
    if out.exists():
        old = job_dir / "previous"
        os.replace(out, old)  # both in place until the new one is
    out.parent.mkdir(parents=True, exist_ok=True)
    os.replace(merged, out)
    return out


# -- workers -----------------------------------------------------------------------------------


def split_contiguous(indices: list[int], workers: int) -> list[list[int]]:
    """Contiguous blocks of nearly equal size (chunks hold contiguous runs of indices)."""
    workers = max(1, min(workers, len(indices)))
    size, extra = divmod(len(indices), workers)
    blocks, start = [], 0
    for w in range(workers):
        end = start + size + (1 if w < extra else 0)
        blocks.append(indices[start:end])
        start = end
    return [b for b in blocks if b]


def run_workers(config: CollectConfig, missing: list[int], job_dir: Path, meta: dict,
                progress: bool) -> int:
    if not missing:
        return 0
    tasks = [WorkerTask(w, block, config, str(job_dir))
             for w, block in enumerate(split_contiguous(missing, config.workers))]
    label = f"collect {_policy_label(config)}"
    done_before = config.attempts - len(missing)
    with attempt_progress(config.attempts, label, progress, completed=done_before) as bar:
        if len(tasks) == 1 and config.executor == "local":
            return collect_worker(tasks[0], lambda success: bar.advance(success))
        if config.executor == "ray":
            return _run_ray(tasks, config, bar)
        return _run_processes(tasks, bar)


def collect_worker(task: WorkerTask, report) -> int:
    """One worker: its own scene, its own chunks; ``report(success)`` after each attempt."""
    from graspcycle.collectors.catalog import load_catalog
    from graspcycle.collectors.check import make_cycle_config
    from graspcycle.collectors.cycle import GraspCycle
    from graspcycle.collectors.policies import make_policy
    from graspcycle.datasets.chunks import ChunkedAttemptWriter

    config = task.config
    cycle_config = make_cycle_config(config.n_actions, config.camera, config.detector,
                                     config.placement)
    cycle_config.log_scene = config.log_scene
    position_model = load_position_model(config.position)
    policy = make_policy(config.policy, config.epsilon, config.device)
    cycle = GraspCycle(cycle_config, load_catalog(_objects_path(config)), seed=config.seed,
                       position_model=position_model)
    scene_shape = (config.camera[1], config.camera[0]) if config.log_scene else None
    try:
        with ChunkedAttemptWriter(task.job_dir, task.worker_id, config.chunk_size,
                                  crop_size=cycle_config.crop.size,
                                  scene_shape=scene_shape) as writer:
            for index in task.indices:
                record = cycle.run(policy, index)
                writer.write(record)
                report(record.success)
    finally:
        cycle.close()
    return len(task.indices)


def load_position_model(path: str | None):
    if path is None:
        return None
    from graspcycle.trainers.position import PositionModel  # lazy: only when asked for

    if not Path(path).is_file():
        raise GraspcycleError(f"position model not found: {path}")
    return PositionModel.load(path)


def _process_main(task: WorkerTask, events) -> None:
    """Entry point of a local worker process."""
    _die_with_parent()
    try:
        collect_worker(task, lambda success: events.put(("attempt", success)))
        events.put(("done", task.worker_id))
    except GraspcycleError as exc:
        events.put(("error", str(exc)))
    except BaseException as exc:  # a bug: report it, with its type, to the driver
        events.put(("error", f"worker {task.worker_id} crashed: {type(exc).__name__}: {exc}"))


def _die_with_parent() -> None:
    """A worker must not outlive a killed driver, or a resumed job would race with it."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL)
    except OSError:  # not Linux: the driver's exit still ends the queue reads
        pass


def _run_processes(tasks: list[WorkerTask], bar) -> int:
    context = multiprocessing.get_context("spawn")  # PyBullet and torch dislike fork
    events = context.Queue()
    processes = [context.Process(target=_process_main, args=(t, events), daemon=True)
                 for t in tasks]
    for process in processes:
        process.start()
    try:
        _drain(events, len(tasks), bar, lambda: [p.exitcode for p in processes])
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
        events.close()
        events.join_thread()
    return sum(len(t.indices) for t in tasks)


def _drain(events, n_workers: int, bar, exit_codes) -> None:
    finished = 0
    while finished < n_workers:
        try:
            kind, value = events.get(timeout=1.0)
        except queue_module.Empty:
            codes = exit_codes()
            if any(code not in (None, 0) for code in codes):
                raise GraspcycleError(f"a collection worker died (exit codes {codes}); "
                                      "run again with --resume") from None
            continue
        if kind == "attempt":
            bar.advance(value)
        elif kind == "done":
            finished += 1
        else:
            raise GraspcycleError(value)


def _run_ray(tasks: list[WorkerTask], config: CollectConfig, bar) -> int:
    try:
        import ray
        from ray.util.queue import Queue
    except ImportError:
        raise GraspcycleError("the ray executor needs Ray: install graspcycle[ray]") from None
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=config.ray_address, include_dashboard=False,
                     log_to_driver=False, num_cpus=None if config.ray_address else len(tasks))
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise GraspcycleError(f"cannot reach the Ray cluster at {config.ray_address}: "
                                  f"{str(exc).splitlines()[0]}") from None
    try:
        events = Queue()
        remote = ray.remote(num_cpus=1)(_ray_worker)
        refs = [remote.remote(t, events) for t in tasks]
        _drain(events, len(tasks), bar, lambda: _ray_failures(ray, refs))
        ray.get(refs)
        return sum(len(t.indices) for t in tasks)
    finally:
        if started_here:
            ray.shutdown()


def _ray_worker(task: WorkerTask, events) -> None:
    try:
        collect_worker(task, lambda success: events.put(("attempt", success)))
        events.put(("done", task.worker_id))
    except GraspcycleError as exc:
        events.put(("error", str(exc)))


def _ray_failures(ray, refs) -> list:
    ready, _ = ray.wait(refs, timeout=0, num_returns=len(refs))
    codes = []
    for ref in ready:
        try:
            ray.get(ref)
            codes.append(0)
        except Exception:  # a task that raised
            codes.append(1)
    return codes + [None] * (len(refs) - len(ready))
