"""Trainers: the position mapping (GA, LR, PI, exact camera models) and grasp orientation."""
