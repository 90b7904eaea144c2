"""The paper's two Q-networks for the grasp angle: GDQN and MVGG16 (section 4.2).

Each model is an :class:`OrientationQNet`: ``preprocess`` (stored uint8 crop to model input, see
:mod:`.preprocess`), ``trunk`` (frozen layers; empty for GDQN) and ``head`` (the trainable
layers), mapping crops ``[B, S, S, 3]`` to Q-values ``[B, nA]``.

GDQN, exactly as the paper describes it: 84x84x1 grayscale -> conv 16 8x8 stride 4 + ReLU (20x20)
-> conv 32 4x4 stride 2 + ReLU (9x9) -> FC 256 + ReLU -> FC nA. Parameters:
16*64+16 + 32*16*16+32 + 2592*256+256 + 256*nA+nA = 673,843 for nA = 3 (the paper's "673k").

MVGG16. The paper: a pre-trained VGG16, "the first twenty layers" frozen, then "four FC layers
with 1024, 512 and 3 neurons", ReLU on the first three, softmax on the last, "2M" trainable
parameters, on 200x200x3 input. Reading used here, the only one that fits all of those figures:

- "twenty layers" are Keras layers: VGG16 without its top is 19 layers (input, 13 conv, 5 pools);
  the 20th is a global average pooling. So the whole conv trunk (torchvision's ``vgg16().features``,
  14,714,688 parameters) is frozen, and the 6x6x512 map of a 200x200 input pools to 512 values.
  Flattening the 6x6x512 map instead would put 18.9M parameters in the first FC layer alone.
- the four FC layers are 1024, 1024, 512 and nA (the list names three distinct widths):
  512*1024+1024 + 1024*1024+1024 + 1024*512+512 + 512*nA+nA = 2,101,251 trainable parameters for
  nA = 3 ("2M"). With 1024, 512, 512, nA it would be 1.3M; without the fourth layer 1.05M.

The frozen trunk depends only on the crop, so its 512 features can be computed once per crop and
cached (:meth:`OrientationQNet.features`); a training step then costs only the head.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import torch
from torch import nn

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation.preprocess import (
    CropPreprocess,
    gdqn_preprocess,
    mvgg16_preprocess,
)

log = logging.getLogger(__name__)

MODELS = ("gdqn", "mvgg16")
HEADS = ("linear", "softmax")
MVGG16_FC = (1024, 1024, 512)
VGG16_FEATURES = 512


class OrientationQNet(nn.Module):
    """crops uint8 ``[..., S, S, 3]`` -> Q-values ``[..., nA]``: preprocess, trunk, head."""

    def __init__(
        self,
        name: str,
        n_actions: int,
        preprocess: CropPreprocess,
        trunk: nn.Module,
        head: nn.Module,
        head_kind: str = "linear",
    ):
        super().__init__()
        self.name = name
        self.n_actions = int(n_actions)
        self.head_kind = head_kind
        self.preprocess = preprocess
        self.trunk = trunk
        self.head = head
        self.frozen_trunk = any(True for _ in trunk.parameters())
        trunk.requires_grad_(False)

    def train(self, mode: bool = True):
        super().train(mode)
        self.trunk.eval()  # frozen: no layer there changes with mode today, and none ever should
        return self

    def features(self, crops: torch.Tensor) -> torch.Tensor:
        """The frozen trunk's output for uint8 crops (what the feature cache holds)."""
        lead = crops.shape[:-3]
        x = self.preprocess(crops.reshape(-1, *crops.shape[-3:]))
        out = self.trunk(x)
        return out.reshape(*lead, *out.shape[1:])

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        lead = crops.shape[:-3]
        q = self.head(self.trunk(self.preprocess(crops.reshape(-1, *crops.shape[-3:]))))
        return q.reshape(*lead, q.shape[-1])

    def trainable_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def describe(self) -> dict:
        return {
            "model": self.name,
            "n_actions": self.n_actions,
            "head": self.head_kind,
            "input_size": self.preprocess.size,
            "input_channels": self.preprocess.channels,
            "frozen_trunk": self.frozen_trunk,
            "trainable_parameters": self.trainable_parameters(),
            "total_parameters": sum(p.numel() for p in self.parameters()),
        }


def gdqn(n_actions: int) -> OrientationQNet:
    """The paper's GDQN (673,843 parameters for 3 actions)."""
    head = nn.Sequential(
        nn.Conv2d(1, 16, kernel_size=8, stride=4),
        nn.ReLU(),
        nn.Conv2d(16, 32, kernel_size=4, stride=2),
        nn.ReLU(),
        nn.Flatten(),
        nn.Linear(32 * 9 * 9, 256),
        nn.ReLU(),
        nn.Linear(256, n_actions),
    )
    return OrientationQNet("gdqn", n_actions, gdqn_preprocess(), nn.Identity(), head, "linear")


def vgg16_trunk() -> nn.Sequential:
    """torchvision's VGG16 conv layers (``vgg16().features``, same indices), He-initialised.

    Built from ``torchvision.models.vgg.make_layers`` rather than ``vgg16()`` so that the 102M
    classifier parameters are never allocated; imported here so that GDQN needs no torchvision.
    """
    from torchvision.models.vgg import cfgs, make_layers

    features = make_layers(cfgs["D"], batch_norm=False)
    for m in features.modules():  # as torchvision.models.VGG.__init__ does
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            nn.init.constant_(m.bias, 0)
    return features


def load_vgg16_weights(features: nn.Sequential, path: str | Path) -> None:
    """Load the conv weights of a torchvision vgg16 state dict (``.pth`` or ``.safetensors``)."""
    path = Path(path)
    if not path.is_file():
        raise GraspcycleError(f"VGG16 weights not found: {path}")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path))
        else:  # weights_only: a state dict is tensors only, so never run a pickle's code
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the user's to fix
        raise GraspcycleError(f"{path}: not a readable state dict ({exc})") from None
    if isinstance(state, dict) and "state_dict" in state:
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise GraspcycleError(f"{path}: expected a torchvision vgg16 state dict")
    sub = {k[len("features.") :]: v for k, v in state.items() if k.startswith("features.")}
    expected = features.state_dict()
    missing = sorted(set(expected) - set(sub))
    wrong = [k for k in expected if k in sub and tuple(sub[k].shape) != tuple(expected[k].shape)]
    if missing or wrong:
        raise GraspcycleError(
            f"{path}: not a vgg16 state dict (missing {missing[:3]}, wrong shape {wrong[:3]})"
        )
    features.load_state_dict({k: sub[k] for k in expected})


def mvgg16(
    n_actions: int,
    head: str = "linear",
    vgg_weights: str | Path | None = None,
    warn_random: bool = True,
) -> OrientationQNet:
    """The paper's MVGG16 in the reading of the module docstring (2,101,251 trainable for nA=3).

    ``vgg_weights``: a local torchvision vgg16 state dict for the frozen trunk. Without one the
    trunk keeps its random initialisation (and a warning says so), which is only good for tests.
    """
    if head not in HEADS:
        raise GraspcycleError(f"unknown head {head!r}; use one of {', '.join(HEADS)}")
    features = vgg16_trunk()
    if vgg_weights is not None:
        load_vgg16_weights(features, vgg_weights)
    elif warn_random:
        msg = "MVGG16 without vgg_weights: the frozen VGG16 trunk is randomly initialised"
        warnings.warn(msg, stacklevel=2)
        log.warning(msg)
    trunk = nn.Sequential(features, nn.AdaptiveAvgPool2d(1), nn.Flatten())
    layers: list[nn.Module] = []
    width = VGG16_FEATURES
    for out in MVGG16_FC:
        layers += [nn.Linear(width, out), nn.ReLU()]
        width = out
    layers.append(nn.Linear(width, n_actions))
    if head == "softmax":
        # The paper ends with a softmax. A Q-head must be linear: Q-values are expected returns
        # (here success probabilities that need not sum to one over the angles), and a softmax
        # forces them to, so the TD target of the logged action also pushes every other angle.
        # Kept only to reproduce the paper's network; "linear" is the default.
        layers.append(nn.Softmax(dim=-1))
    return OrientationQNet(
        "mvgg16", n_actions, mvgg16_preprocess(), trunk, nn.Sequential(*layers), head
    )


def build_model(
    name: str,
    n_actions: int,
    head: str = "linear",
    vgg_weights: str | Path | None = None,
    warn_random: bool = True,
) -> OrientationQNet:
    """GDQN or MVGG16 by name. GDQN's output is always linear (``head`` applies to MVGG16)."""
    if name == "gdqn":
        if head != "linear":
            raise GraspcycleError("GDQN has a linear Q output; head='softmax' is for MVGG16")
        return gdqn(n_actions)
    if name == "mvgg16":
        return mvgg16(n_actions, head=head, vgg_weights=vgg_weights, warn_random=warn_random)
    raise GraspcycleError(f"unknown orientation model {name!r}; use one of {', '.join(MODELS)}")
