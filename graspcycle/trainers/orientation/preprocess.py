"""One path from the stored crop to each model's input, and rotation augmentation.

The attempt dataset stores the crop as uint8 HWC RGB of any square size S (200 by default). Both
models take that crop and turn it into their input inside the Q-network (:class:`CropPreprocess`
is its first module), so training, evaluation, the gymnasium env and the collectors' model policy
all share one preprocessing path and nothing upstream has to know a model's input format.

Angle convention (used by :func:`rotate_crops`): an action angle theta = a * step is measured
counter-clockwise *as the crop is displayed* (rows top to bottom, columns left to right). A camera
that looks down on the table shows a counter-clockwise turn about the world's up axis as a
counter-clockwise turn on screen, so with the gripper angle measured about the up axis the two
agree (``sign=+1``); a mirrored image needs ``sign=-1``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

# ITU-R BT.601 luma, as OpenCV's and PIL's RGB-to-gray conversions use.
GRAY_WEIGHTS = (0.299, 0.587, 0.114)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class CropPreprocess(nn.Module):
    """uint8 crops ``[..., S, S, 3]`` (HWC RGB) to float model input ``[..., C, size, size]``.

    Steps, in this order: to float, channels first, optional grayscale (BT.601), resize to
    ``size`` (bilinear with antialiasing; skipped when S == size), scale to [0, 1], optional
    per-channel normalisation. Any number of leading batch dimensions is accepted.
    """

    def __init__(
        self,
        size: int,
        grayscale: bool,
        mean: tuple[float, ...] | None = None,
        std: tuple[float, ...] | None = None,
    ):
        super().__init__()
        self.size = int(size)
        self.grayscale = bool(grayscale)
        channels = 1 if grayscale else 3
        # Non-persistent buffers: they follow .to(device) but stay out of model.safetensors, whose
        # preprocessing is described in config.json instead.
        self.register_buffer("gray", torch.tensor(GRAY_WEIGHTS).view(1, 3, 1, 1), persistent=False)
        self.normalise = mean is not None
        mean = mean or (0.0,) * channels
        std = std or (1.0,) * channels
        self.register_buffer("mean", torch.tensor(mean).view(1, channels, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, channels, 1, 1), persistent=False)

    @property
    def channels(self) -> int:
        return 1 if self.grayscale else 3

    def describe(self) -> dict:
        """The preprocessing as JSON, for config.json."""
        return {
            "input": "uint8 [..., S, S, 3] RGB crop, any square S",
            "grayscale": "bt601" if self.grayscale else None,
            "resize": {"size": self.size, "mode": "bilinear", "antialias": "when shrinking"},
            "scale": 1 / 255,
            "normalise": (
                {"mean": self.mean.flatten().tolist(), "std": self.std.flatten().tolist()}
                if self.normalise
                else None
            ),
            "output": f"float32 [..., {self.channels}, {self.size}, {self.size}]",
        }

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        if crops.dim() < 3 or crops.shape[-1] != 3 or crops.shape[-2] != crops.shape[-3]:
            raise ValueError(
                f"expected square RGB crops [..., S, S, 3], got shape {tuple(crops.shape)}"
            )
        lead = crops.shape[:-3]
        s = crops.shape[-2]
        x = crops.reshape(-1, s, s, 3).permute(0, 3, 1, 2).to(self.mean.dtype)
        if self.grayscale:
            x = (x * self.gray).sum(1, keepdim=True)
        if s != self.size:
            x = F.interpolate(
                x,
                size=(self.size, self.size),
                mode="bilinear",
                align_corners=False,
                antialias=s > self.size,  # antialiasing matters when shrinking only
            )
        x = x * (1.0 / 255.0)
        if self.normalise:
            x = (x - self.mean) / self.std
        return x.reshape(*lead, self.channels, self.size, self.size)


def gdqn_preprocess() -> CropPreprocess:
    """The paper's GDQN input: 84x84x1 grayscale in [0, 1]."""
    return CropPreprocess(84, grayscale=True)


def mvgg16_preprocess() -> CropPreprocess:
    """The paper's MVGG16 input: 200x200x3, ImageNet-normalised as torchvision's VGG16 expects."""
    return CropPreprocess(200, grayscale=False, mean=IMAGENET_MEAN, std=IMAGENET_STD)


def shrink_crops(obs: torch.Tensor, size: int, batch_size: int = 256) -> torch.Tensor:
    """uint8 crops ``[N, S, S, 3]`` resized once to ``[N, size, size, 3]`` uint8 when S > size.

    The same bilinear, antialiased resize as :class:`CropPreprocess` (applied per channel, so it
    commutes with the grayscale step), rounded to uint8: a model fed the result skips its own
    resize and sees its input within half a grey level of the full-size path. Crops no larger
    than ``size`` come back unchanged.
    """
    s = obs.shape[-2]
    if s <= size:
        return obs
    out = []
    for start in range(0, obs.shape[0], batch_size):
        x = obs[start : start + batch_size].permute(0, 3, 1, 2).float()
        x = F.interpolate(
            x, size=(size, size), mode="bilinear", align_corners=False, antialias=True
        )
        out.append(x.round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous())
    return torch.cat(out) if out else obs[:, :size, :size]


def rotate_crops(
    obs: torch.Tensor, k_steps: int | torch.Tensor, step_radians: float, sign: int = 1
) -> torch.Tensor:
    """Rotate uint8 crops ``[B, S, S, 3]`` (or one ``[S, S, 3]``) about their centre.

    Crop b turns by ``sign * k_steps[b] * step_radians`` counter-clockwise as displayed (see the
    module docstring), so an object's best action index moves by ``+k_steps[b]``
    (see :func:`shift_actions`). Pixels that come from outside the crop repeat the border (the
    table around the object). Multiples of 90 degrees are exact.
    """
    single = obs.dim() == 3
    x = obs.unsqueeze(0) if single else obs
    b = x.shape[0]
    k = torch.as_tensor(k_steps, device=x.device).reshape(-1)
    if k.numel() == 1:
        k = k.expand(b)
    angle = sign * k.to(torch.float64) * float(step_radians)
    # Exact for right angles: rounding cos/sin of k * pi / 2 avoids 1e-16 terms in the grid.
    cos = torch.cos(angle)
    sin = torch.sin(angle)
    quarter = torch.isclose(torch.remainder(angle, math.pi / 2), torch.zeros_like(angle), atol=1e-9)
    cos = torch.where(quarter, cos.round(), cos)
    sin = torch.where(quarter, sin.round(), sin)
    # affine_grid maps output to input coordinates, x right and y down. Turning the content by
    # +angle counter-clockwise on screen takes an input point to R q with
    # R = [[cos, sin], [-sin, cos]] in these axes, so the grid holds R^-1.
    theta = torch.zeros(b, 2, 3, dtype=torch.float32, device=x.device)
    theta[:, 0, 0] = cos
    theta[:, 0, 1] = -sin
    theta[:, 1, 0] = sin
    theta[:, 1, 1] = cos
    img = x.permute(0, 3, 1, 2).float()
    grid = F.affine_grid(theta, list(img.shape), align_corners=False)
    out = F.grid_sample(img, grid, mode="bilinear", padding_mode="border", align_corners=False)
    out = out.round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous()
    return out[0] if single else out


def shift_actions(
    actions: torch.Tensor, k_steps: int | torch.Tensor, n_actions: int, wraps: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """The action indices after rotating the crops by ``k_steps``, and which stay valid.

    Over a range of pi (``wraps``) index nA is index 0 again, so every shift is valid (mod nA);
    over pi/2 (3 actions: 0, 45, 90 degrees) only shifts that stay within 0..nA-1 are.
    """
    shifted = actions + torch.as_tensor(k_steps, device=actions.device)
    if wraps:
        return torch.remainder(shifted, n_actions), torch.ones_like(shifted, dtype=torch.bool)
    valid = (shifted >= 0) & (shifted < n_actions)
    return shifted.clamp(0, n_actions - 1), valid


def random_rotation_steps(
    actions: torch.Tensor, n_actions: int, wraps: bool, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Random valid rotation steps for a batch of logged actions (k = 0 included).

    Wrapping spaces draw k uniformly in 0..nA-1; the 3-action space draws the new action
    uniformly in 0..2, so k = new - old always stays in range.
    """
    device = generator.device if generator is not None else actions.device
    draw = torch.randint(0, n_actions, actions.shape, generator=generator, device=device)
    draw = draw.to(actions.device)
    return draw if wraps else draw - actions
