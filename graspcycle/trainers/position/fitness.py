"""The eight fitness functions of the paper's Table 1, vectorised over a GA population.

The paper writes each fitness as ``E = sum_i <expression>`` with R and I the 3 x n matrices of
robot and image points and M the 3 x 3 mapping. Our reading of each (every "inverse" of a
non-square matrix is the Moore-Penrose pseudo-inverse ``+``; every "sum" of a matrix expression is
the sum of its squared entries, the paper's quadratic loss, eq. 7, because the signed sum of a
residual has no minimum):

1. ``R - M I``            -> ``||R - M I||^2``: the squared position error (least squares).
2. ``M I - R``            -> the same objective as 1 (the sign vanishes under the square).
3. ``R I^-1 - M``         -> ``||R I^+ - M||^2``: distance of M from the pseudo-inverse solution
                             ``R I^+ = R I^T (I I^T)^-1`` (eq. 25). The summand does not depend on
                             the observation index, so the sum over i only multiplies by n, which
                             is dropped. Its minimiser is PI exactly.
4. ``M - R I^-1``         -> the same objective as 3.
5. ``R^-1 M - I^-1``      -> ``||R^+ M - I^+||^2`` (n x 3 matrices): from R = M I with square
                             invertible matrices, ``R^-1 M = I^-1``. Its least-squares minimiser
                             is ``pinv(R^+) I^+ = R I^+``, PI again, through a different landscape.
6. ``I^-1 - R^-1 M``      -> the same objective as 5.
7. ``M^-1 R - I^-1``      -> ``||M^-1 R - I||^2``: the residual in image space. Taken literally the
                             expression subtracts an n x 3 matrix from a 3 x n one, and for square
                             invertible matrices R = M I gives ``M^-1 R = I``, not ``I^-1``, so we
                             read the superscript on I as a typo. The minimiser is the reverse
                             regression (I on R), which is not the least-squares M.
8. ``I^-1 - M^-1 R``      -> the same objective as 7.

All fitnesses are evaluated on the scaled problem ``Rs = G Is`` of :class:`ScaledProblem` (every
column of I and of R divided by its RMS), which is the same equation in dimensionless units, so
pixel, metre and depth terms weigh alike. The minimisers of 1-6 do not change under this scaling;
for 7-8 it turns the image-space residual into relative units instead of mixing pixels and metres.
Lower is better; a singular individual gets ``inf``.
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.position.models import column_scale

FITNESS_IDS = tuple(range(1, 9))

FITNESS_FORMULAS = {
    1: "E = sum R - M I",
    2: "E = sum M I - R",
    3: "E = sum R I^-1 - M",
    4: "E = sum M - R I^-1",
    5: "E = sum R^-1 M - I^-1",
    6: "E = sum I^-1 - R^-1 M",
    7: "E = sum M^-1 R - I^-1",
    8: "E = sum I^-1 - M^-1 R",
}

FITNESS_READINGS = {
    1: "||R - M I||^2",
    2: "||R - M I||^2 (same as 1)",
    3: "||R pinv(I) - M||^2",
    4: "||R pinv(I) - M||^2 (same as 3)",
    5: "||pinv(R) M - pinv(I)||^2",
    6: "||pinv(R) M - pinv(I)||^2 (same as 5)",
    7: "||inv(M) R - I||^2 (image space)",
    8: "||inv(M) R - I||^2 (same as 7)",
}


@dataclass
class ScaledProblem:
    """``R = M I`` rewritten as ``Rs = G Is`` with unit-RMS rows: ``M = diag(t) G diag(1/s)``."""

    s: np.ndarray  # (3,) RMS of each image column
    t: np.ndarray  # (3,) RMS of each robot axis
    Is: np.ndarray  # 3 x n
    Rs: np.ndarray  # 3 x n

    @classmethod
    def from_points(cls, I: np.ndarray, R: np.ndarray) -> ScaledProblem:
        s, t = column_scale(I), column_scale(R)
        return cls(s=s, t=t, Is=(I / s).T.copy(), Rs=(R / t).T.copy())

    def to_matrix(self, genes: np.ndarray) -> np.ndarray:
        """Raw 3 x 3 M (or (P, 3, 3)) from genes (9,) or (P, 9) of the scaled matrix G."""
        G = np.asarray(genes).reshape(*np.shape(genes)[:-1], 3, 3)
        return self.t[:, None] * G / self.s[None, :]

    def to_genes(self, M: np.ndarray) -> np.ndarray:
        """Genes (9,) of the scaled matrix for a raw 3 x 3 M."""
        return (M / self.t[:, None] * self.s[None, :]).reshape(9)

    def pi_genes(self) -> np.ndarray:
        return (self.Rs @ np.linalg.pinv(self.Is)).reshape(9)


def batch_inv3(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses of (P, 3, 3) matrices by the adjugate, and a mask of the usable (non-singular) ones.

    No exception on a singular member (``np.linalg.inv`` raises for the whole batch).
    """
    r0, r1, r2 = G[:, 0, :], G[:, 1, :], G[:, 2, :]
    c0, c1, c2 = np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)
    det = np.einsum("pi,pi->p", r0, c0)
    scale = np.abs(G).reshape(len(G), -1).max(axis=1) ** 3
    ok = np.abs(det) > 1e-12 * np.where(scale > 0, scale, 1.0)
    safe = np.where(ok, det, 1.0)
    inv = np.stack([c0, c1, c2], axis=2) / safe[:, None, None]
    return inv, ok


class Fitness:
    """Table 1 fitness ``fid`` on a scaled problem: ``__call__(genes (P, 9)) -> E (P,)``."""

    def __init__(self, fid: int, problem: ScaledProblem):
        if fid not in FITNESS_IDS:
            raise GraspcycleError(f"unknown fitness function {fid!r}; use 1 to 8 (Table 1)")
        self.fid = fid
        self.problem = problem
        Is, Rs = problem.Is, problem.Rs
        if fid in (3, 4):
            self._target = Rs @ np.linalg.pinv(Is)  # R I^+, 3 x 3
        elif fid in (5, 6):
            self._Rp = np.linalg.pinv(Rs)  # n x 3
            self._Ip = np.linalg.pinv(Is)  # n x 3

    def __call__(self, genes: np.ndarray) -> np.ndarray:
        G = np.asarray(genes, dtype=np.float64).reshape(-1, 3, 3)
        p = self.problem
        if self.fid in (1, 2):
            res = p.Rs[None] - G @ p.Is[None]
        elif self.fid in (3, 4):
            res = self._target[None] - G
        elif self.fid in (5, 6):
            res = self._Rp[None] @ G - self._Ip[None]
        else:
            inv, ok = batch_inv3(G)
            res = inv @ p.Rs[None] - p.Is[None]
            E = np.einsum("pij,pij->p", res, res)
            return np.where(ok & np.isfinite(E), E, np.inf)
        E = np.einsum("pij,pij->p", res, res)
        return np.where(np.isfinite(E), E, np.inf)
