# Training objects: regular boxes and lying cylinders longer than the gripper's 8 cm opening
# (so the angle matters), in several sizes, aspect ratios and colours.
objects:
  - {name: box_12x3x3, shape: box, size: [0.12, 0.03, 0.03], mass: 0.10, color: [0.85, 0.10, 0.10, 1.0]}
  - {name: box_14x2.5x4, shape: box, size: [0.14, 0.025, 0.04], mass: 0.12, color: [0.10, 0.65, 0.15, 1.0]}
  - {name: box_10x4x3, shape: box, size: [0.10, 0.04, 0.03], mass: 0.10, color: [0.10, 0.20, 0.85, 1.0]}
  - {name: box_16x3x2.5, shape: box, size: [0.16, 0.03, 0.025], mass: 0.12, color: [0.95, 0.85, 0.10, 1.0]}
  - {name: box_11x5x2, shape: box, size: [0.11, 0.05, 0.02], mass: 0.08, color: [0.55, 0.10, 0.70, 1.0]}
  - {name: rod_r1.5_l14, shape: cylinder, size: [0.015, 0.14], lying: true, mass: 0.10, color: [0.10, 0.75, 0.80, 1.0]}
  - {name: rod_r2_l12, shape: cylinder, size: [0.02, 0.12], lying: true, mass: 0.12, color: [0.95, 0.45, 0.05, 1.0]}
  - {name: rod_r1.2_l18, shape: cylinder, size: [0.012, 0.18], lying: true, mass: 0.10, color: [0.15, 0.15, 0.15, 1.0]}
