# configs/paper.yaml reduced to a few episodes, so that CI runs the whole grid's code paths in
# minutes: 3 / 12 / 24 actions with GDQN online, MVGG16 beside GDQN at 12 actions, and one
# offline model from the logged replay. The numbers it gives mean little; its report has every
# section of the full run's.
name: paper-ci
seed: 0
objects: configs/objects/train.yaml
test_objects: null
workers: 1
executor: local
camera: [320, 240]
calibrate: {points: 16, z_range: [0.0, 0.10], pixel_noise: 0.5, depth_noise: 0.001}
position: {method: all, fitness: 3, test_size: 4, splits: 3, use: fitted}
collect: {attempts: 24, policy: random}
experiments:
  - {name: gdqn-3-online, model: gdqn, actions: 3, mode: online, episodes: 12, toc: 6, tmc: 3}
  - {name: gdqn-12-online, model: gdqn, actions: 12, mode: online, episodes: 12, toc: 6, tmc: 3}
  - {name: gdqn-24-online, model: gdqn, actions: 24, mode: online, episodes: 12, toc: 6, tmc: 3}
  - {name: mvgg16-12-online, model: mvgg16, actions: 12, mode: online, episodes: 8, toc: 6, tmc: 3}
  - {name: gdqn-12-offline, model: gdqn, actions: 12, mode: offline, updates: 30}
evaluate: {attempts: 10, baselines: [random], on_test_objects: false}
ope: {enabled: true, attempts: 12, epsilon: 0.3, bootstrap: 100}
