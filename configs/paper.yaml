# The paper's experiment grid (sections 4 and 5).
# Position: GA with the 8 fitness functions of Table 1, LR and PI (Table 2), with the affine and
# pinhole camera models beside them. Orientation: 3, 12 and 24 actions x GDQN and MVGG16, trained
# online by Algorithm 2 as the paper did (1000 episodes, TOC 100, TMC 50, replay 1000), and offline
# from the logged replay of a random policy. Every model is evaluated greedily against the
# random, oracle and principal-axis baselines on the same object poses.
name: paper
seed: 0
objects: configs/objects/train.yaml
test_objects: configs/objects/test.yaml
workers: 2
executor: local
camera: [320, 240]
calibrate: {points: 50, z_range: [0.0, 0.10], pixel_noise: 0.5, depth_noise: 0.001}
position: {method: all, fitness: 3, test_size: 10, splits: 20, use: fitted}
collect: {attempts: 1000, policy: random}
experiments:
  - {name: gdqn-3-online, model: gdqn, actions: 3, mode: online, episodes: 1000, toc: 100, tmc: 50}
  - {name: gdqn-12-online, model: gdqn, actions: 12, mode: online, episodes: 1000, toc: 100, tmc: 50}
  - {name: gdqn-24-online, model: gdqn, actions: 24, mode: online, episodes: 1000, toc: 100, tmc: 50}
  - {name: mvgg16-3-online, model: mvgg16, actions: 3, mode: online, episodes: 1000, toc: 100, tmc: 50}
  - {name: mvgg16-12-online, model: mvgg16, actions: 12, mode: online, episodes: 1000, toc: 100, tmc: 50}
  - {name: mvgg16-24-online, model: mvgg16, actions: 24, mode: online, episodes: 1000, toc: 100, tmc: 50}
  - {name: gdqn-3-offline, model: gdqn, actions: 3, mode: offline, updates: 3000}
  - {name: gdqn-12-offline, model: gdqn, actions: 12, mode: offline, updates: 3000}
  - {name: gdqn-24-offline, model: gdqn, actions: 24, mode: offline, updates: 3000}
  - {name: mvgg16-3-offline, model: mvgg16, actions: 3, mode: offline, updates: 3000}
  - {name: mvgg16-12-offline, model: mvgg16, actions: 12, mode: offline, updates: 3000}
  - {name: mvgg16-24-offline, model: mvgg16, actions: 24, mode: offline, updates: 3000}
evaluate: {attempts: 100, baselines: [random, oracle, pca], on_test_objects: true}
ope: {enabled: true, attempts: 300, epsilon: 0.3, bootstrap: 1000}
