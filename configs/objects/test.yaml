# Held-out objects: none of these sizes or colours is in train.yaml.
objects:
  - {name: box_13x2.5x3, shape: box, size: [0.13, 0.025, 0.03], mass: 0.10, color: [0.95, 0.30, 0.60, 1.0]}
  - {name: box_15x3.5x2.5, shape: box, size: [0.15, 0.035, 0.025], mass: 0.12, color: [0.20, 0.45, 0.25, 1.0]}
  - {name: box_9.5x3x3.5, shape: box, size: [0.095, 0.03, 0.035], mass: 0.09, color: [0.25, 0.55, 0.95, 1.0]}
  - {name: box_12x4.5x2, shape: box, size: [0.12, 0.045, 0.02], mass: 0.09, color: [0.60, 0.85, 0.20, 1.0]}
  - {name: box_17x2x3, shape: box, size: [0.17, 0.02, 0.03], mass: 0.11, color: [0.45, 0.25, 0.10, 1.0]}
  - {name: rod_r1.8_l13, shape: cylinder, size: [0.018, 0.13], lying: true, mass: 0.11, color: [0.75, 0.05, 0.35, 1.0]}
  - {name: rod_r1_l16, shape: cylinder, size: [0.010, 0.16], lying: true, mass: 0.08, color: [0.05, 0.40, 0.55, 1.0]}
  - {name: rod_r2.2_l11, shape: cylinder, size: [0.022, 0.11], lying: true, mass: 0.13, color: [0.85, 0.75, 0.90, 1.0]}
