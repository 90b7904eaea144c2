# The embedded default behind `make demo`: every stage once, small enough for 2 cores in
# under 10 minutes. Writes runs/quickstart/report.html.
name: quickstart
seed: 0
objects: configs/objects/train.yaml
test_objects: configs/objects/test.yaml
workers: 2
executor: local          # or ray (with ray_address for a cluster)
camera: [320, 240]
calibrate: {points: 50, z_range: [0.0, 0.10], pixel_noise: 0.5, depth_noise: 0.001}
position: {method: all, fitness: 3, splits: 20, use: fitted}
collect: {attempts: 600, policy: random}
experiments:
  - {name: gdqn-12, model: gdqn, actions: 12, mode: offline}
evaluate: {attempts: 50, baselines: [random, oracle, pca], on_test_objects: true}
ope: {enabled: true, attempts: 200, epsilon: 0.3, bootstrap: 500}
