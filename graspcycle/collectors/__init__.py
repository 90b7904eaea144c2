"""PyBullet grasp collection: scene, camera, objects, detectors, robot, grasp cycle, env, jobs."""
