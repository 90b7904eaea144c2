"""The grasp cycle in a real PyBullet scene: the checks of the foundation issue."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from graspcycle.collectors.catalog import load_catalog
from graspcycle.collectors.cycle import CycleConfig, GraspCycle
from graspcycle.collectors.detector import ContourDetector, SegmentationDetector, workspace_mask
from graspcycle.collectors.policies import OraclePolicy, RandomPolicy
from graspcycle.collectors.robot import FINGER_OPEN, NEUTRAL_POSE
from graspcycle.collectors.scene import WORKSPACE_CENTER, WORKSPACE_SIZE
from graspcycle.datasets.schema import ActionSpace, Outcome
from graspcycle.errors import GraspcycleError

GRIPPER_OPENING = 2 * FINGER_OPEN


def run_attempts(catalog, policy, n, seed=7, n_actions=12, **config):
    cycle = GraspCycle(CycleConfig(n_actions=n_actions, placement="every_attempt", **config),
                       catalog, seed=seed)
    try:
        return [cycle.run(policy, i) for i in range(n)]
    finally:
        cycle.close()


@pytest.fixture(scope="module")
def oracle_runs(train_catalog):
    aligned = run_attempts(train_catalog, OraclePolicy(), 50)
    turned = run_attempts(train_catalog, OraclePolicy(offset=math.pi / 2), 50)
    return aligned, turned


def test_oracle_succeeds_on_train_catalog(oracle_runs):
    aligned, _ = oracle_runs
    assert sum(r.success for r in aligned) / len(aligned) >= 0.90


def test_orientation_matters(oracle_runs, train_catalog):
    aligned, turned = oracle_runs
    # The same attempts: same objects and poses, only the angle differs.
    assert [r.object_id for r in aligned] == [r.object_id for r in turned]
    np.testing.assert_allclose([r.object_pose for r in aligned], [r.object_pose for r in turned])
    long_ids = {i for i, o in enumerate(train_catalog.objects) if o.length > GRIPPER_OPENING}
    long_turned = [r for r in turned if r.object_id in long_ids]
    assert len(long_turned) >= 40
    assert sum(r.success for r in long_turned) / len(long_turned) <= 0.15


def test_reward_by_redetection_agrees_with_lift(train_catalog):
    records = run_attempts(train_catalog, RandomPolicy(), 100, seed=11)
    agree = sum((r.reward == 1.0) == r.lifted for r in records)
    assert agree >= 98
    # Random angles must give both outcomes, or the agreement says nothing.
    assert 10 < sum(r.success for r in records) < 90


def test_contour_detector_matches_segmentation(train_catalog):
    cycle = GraspCycle(CycleConfig(placement="every_attempt"), train_catalog, seed=3)
    try:
        scene = cycle.scene
        hx, hy = WORKSPACE_SIZE[0] / 2, WORKSPACE_SIZE[1] / 2
        cx, cy = WORKSPACE_CENTER
        corners = np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy],
                            [cx - hx, cy + hy]])
        contour = ContourDetector(workspace_mask(scene.camera, corners))
        segmentation = SegmentationDetector(lambda: scene.object.body)
        rng = np.random.default_rng(0)
        for _ in range(24):
            scene.place_object(int(rng.integers(len(train_catalog))),
                               *scene.sample_pose(rng, math.pi))
            cycle.robot.reset(NEUTRAL_POSE)
            frame = scene.camera.render()
            truth, seen = segmentation.detect(frame), contour.detect(frame)
            assert truth is not None and seen is not None
            assert np.abs(seen.center - truth.center).max() <= 2.0
            assert seen.crop.shape == truth.crop.shape == (200, 200, 3)
    finally:
        cycle.close()


def test_gymnasium_env_passes_checker():
    env = gym.make("graspcycle/Grasp-v0", n_actions=3).unwrapped
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def _rollout(seed, steps=6):
    env = gym.make("graspcycle/Grasp-v0", n_actions=12)
    env.action_space.seed(seed)
    out = []
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        assert terminated and not truncated
        out.append((int(action), reward, info["record"]["object_pose"].round(6).tolist()))
        obs, info = env.reset()
    env.close()
    return out


def test_same_seed_same_sequence():
    first, second = _rollout(5), _rollout(5)
    assert first == second
    assert first != _rollout(6)


def test_record_holds_every_field(train_catalog):
    (record,) = run_attempts(train_catalog, RandomPolicy(), 1, n_actions=24)
    frame = record.frame()
    assert frame["observation.images.crop"].shape == (200, 200, 3)
    assert frame["observation.bbox"].shape == (4,)
    assert 0 < frame["observation.centroid"][2] < 2  # metric depth
    assert frame["action"][0] == record.action
    assert frame["action.angle"][0] == pytest.approx(record.action * math.pi / 24)
    assert frame["action.propensity"][0] == pytest.approx(1 / 24)
    assert record.outcome in {o.value for o in Outcome}
    assert record.task.startswith("grasp ")


@pytest.mark.parametrize(("n", "degrees"), [
    (3, [0, 45, 90]),
    (12, [15 * i for i in range(12)]),
    (24, [7.5 * i for i in range(24)]),
])
def test_action_spaces(n, degrees):
    space = ActionSpace(n)
    np.testing.assert_allclose(np.degrees(space.angles()), degrees)
    assert space.best_index(math.radians(degrees[1]) + 1e-3) == 1


def test_unsupported_action_count():
    with pytest.raises(GraspcycleError, match="unsupported number of actions 5"):
        ActionSpace(5)


def test_catalog_loads_compound_and_urdf(tmp_path):
    path = tmp_path / "objects.yaml"
    path.write_text("""
objects:
  - name: ell
    shape: compound
    parts:
      - {shape: box, size: [0.10, 0.03, 0.03], offset: [0.0, 0.0, 0.0]}
      - {shape: box, size: [0.03, 0.06, 0.03], offset: [0.035, 0.045, 0.0]}
  - {name: duck, shape: urdf, path: duck_vhacd.urdf, scale: 1.0}
""")
    catalog = load_catalog(path)
    assert [o.name for o in catalog.objects] == ["ell", "duck"]
    cycle = GraspCycle(CycleConfig(placement="every_attempt"), catalog, seed=0)
    try:
        for object_id in range(2):
            cycle.scene.place_object(object_id, 0.5, 0.0, 0.3)
            assert cycle.scene.object_pose()[2] > -0.01  # rests on the table
    finally:
        cycle.close()
