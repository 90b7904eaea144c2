"""PyBullet grasp collection: scene, camera, objects, detectors, robot, grasp cycle, env, jobs."""

import os
import sys


def _import_pybullet_quietly() -> None:
    """PyBullet prints its build time at import; keep the terminal for our own output."""
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        with open(os.devnull, "w") as devnull:
            for fd in saved:
                os.dup2(devnull.fileno(), fd)
            import pybullet  # noqa: F401
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)


_import_pybullet_quietly()


def register_envs() -> None:
    """Register ``graspcycle/Grasp-v0`` (Gymnasium 1.x loads no plugins: importing us does it)."""
    import gymnasium

    if "graspcycle/Grasp-v0" not in gymnasium.registry:
        gymnasium.register(id="graspcycle/Grasp-v0",
                           entry_point="graspcycle.collectors.env:GraspEnv")


register_envs()
