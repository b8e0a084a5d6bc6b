"""Contact models (paper stages 05-06): what wrench a fingertip can apply.

A contact ``i`` at point ``p_i`` with outward normal ``n_i`` applies on the
object a force ``f_i`` and (soft finger) a torsion ``t_i`` about the normal,
i.e. the pure moment ``m_i = t_i n_i``. The normal component is
``f_n = -n . f >= 0`` (fingers push). Cones, with the friction safety factor
``s`` (``mu/s`` and ``gamma/s`` in place of ``mu`` and ``gamma``):

* ``frictionless``: ``f = f_n (-n)``;
* ``hard``: Coulomb cone ``||f_t|| <= mu f_n``;
* ``soft``: the elliptic limit surface ``||(f_t/mu, t/gamma)|| <= f_n``
  (``limit_surface="elliptic"``, the default), or the hard cone and
  ``|t| <= gamma f_n`` separately (``"decoupled"``, the paper's).

Why elliptic by default: a real soft fingertip's friction and torsion share
one limit surface (Howe and Cutkosky; MuJoCo's soft contact, condim 4 with
elliptic cones), so a contact cannot use its whole friction cone and its whole
torsion limit at once. The decoupled pair allows just that: an ellipsoid grasp
using 0.8 of both at once uses 1.28 of what the combined limit allows, and
slips in simulation, while the elliptic solution of the same problem holds.

Cones are exact second-order cones; this module is the numeric model (plain
numpy). How the optimisers pose the cones in CasADi is
:mod:`graspopt.stage1.cones`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..rotations import skew
from .validate import choice, ranged

FloatArray = NDArray[np.float64]

__all__ = ["LIMIT_SURFACES", "MODELS", "ContactModel"]

MODELS = ("frictionless", "hard", "soft")
LIMIT_SURFACES = ("decoupled", "elliptic")


@dataclass(frozen=True)
class ContactModel:
    """A contact model with its friction coefficients.

    Attributes:
        kind: ``frictionless``, ``hard`` or ``soft``.
        mu: Coulomb friction coefficient (0, or 0.01 to 10: :data:`~graspopt.model.ranges.RANGES`).
        torsion_m: torsional friction coefficient ``gamma`` in [m] (soft; 0, or 1e-4 to 10).
        safety: friction safety factor (1 to 10); cones use ``mu/safety`` and
            ``torsion_m/safety``.
        limit_surface: ``decoupled`` or ``elliptic`` (soft fingers).
    """

    kind: str = "soft"
    mu: float = 0.9
    torsion_m: float = 0.005
    safety: float = 1.25
    limit_surface: str = "elliptic"

    def __post_init__(self) -> None:
        choice("contact.model", self.kind, MODELS)
        choice("contact.limit_surface", self.limit_surface, LIMIT_SURFACES)
        object.__setattr__(self, "mu", ranged("contact.mu", self.mu))
        object.__setattr__(self, "torsion_m", ranged("contact.torsion", self.torsion_m))
        object.__setattr__(self, "safety", ranged("contact.safety", self.safety))

    def in_units_of(self, length_m: float) -> ContactModel:
        """The model with its torsion coefficient over ``length_m``: the optimisers' unit coordinates.

        Not validated again: ``torsion / L`` is a number of the unit problem, not a problem file's.
        """
        unit = copy.copy(self)
        object.__setattr__(unit, "torsion_m", self.torsion_m / float(length_m))
        return unit

    # -- effective model -------------------------------------------------------
    @property
    def effective_kind(self) -> str:
        """The model as it acts.

        Hard with ``mu = 0`` is frictionless; soft with no torsion is hard.
        """
        if self.kind == "frictionless" or self.mu == 0.0:
            return "frictionless"
        if self.kind == "hard" or self.torsion_m == 0.0:
            return "hard"
        return "soft"

    @property
    def mu_eff(self) -> float:
        """Friction coefficient used in the cones: ``mu / safety`` (0 if frictionless)."""
        return 0.0 if self.effective_kind == "frictionless" else self.mu / self.safety

    @property
    def torsion_eff_m(self) -> float:
        """Torsion coefficient used in the cones [m]: ``torsion / safety`` (0 unless soft)."""
        return self.torsion_m / self.safety if self.effective_kind == "soft" else 0.0

    @property
    def n_vars(self) -> int:
        """Optimiser variables per contact: 1 (f_n), 3 (f) or 4 (f, t)."""
        return {"frictionless": 1, "hard": 3, "soft": 4}[self.effective_kind]

    def to_dict(self) -> dict[str, Any]:
        """The ``[contact]`` table as understood."""
        return {
            "model": self.kind,
            "mu": self.mu,
            "torsion": self.torsion_m,
            "safety": self.safety,
            "limit_surface": self.limit_surface,
        }

    # -- numeric ---------------------------------------------------------------
    def wrench_basis(self, points: FloatArray, normals: FloatArray) -> FloatArray:
        """Map from contact variables to object wrench, per contact.

        Args:
            points: (..., 3) contact points [m].
            normals: (..., 3) outward unit normals.

        Returns:
            (..., 6, n_vars): column ``k`` is the wrench ``[f; p x f + t n]`` on the
            object of unit variable ``k`` (``f_n``; or ``f_x, f_y, f_z``; and ``t``).
        """
        px = skew(points)
        if self.effective_kind == "frictionless":
            f = -normals[..., None]
            return np.concatenate([f, px @ f], axis=-2)
        eye = np.broadcast_to(np.eye(3), (*points.shape[:-1], 3, 3))
        cols = np.concatenate([eye, px], axis=-2)
        if self.effective_kind == "soft":
            tcol = np.concatenate([np.zeros((*points.shape[:-1], 3)), normals], axis=-1)[..., None]
            cols = np.concatenate([cols, tcol], axis=-1)
        return cols

    def to_contact_variables(self, force: FloatArray, torsion: FloatArray, normals: FloatArray) -> FloatArray:
        """Force (..., 3) and torsion (...) -> contact variables (..., n_vars); inverse of :meth:`split`."""
        if self.effective_kind == "frictionless":
            return np.asarray(-np.sum(force * normals, axis=-1))[..., None]
        if self.effective_kind == "hard":
            return np.asarray(force)
        return np.concatenate([force, np.asarray(torsion)[..., None]], axis=-1)

    def split(self, x: FloatArray, normals: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Contact variables (..., n_vars) -> force (..., 3) [N] and torsion (...) [N m]."""
        if self.effective_kind == "frictionless":
            return -x[..., 0:1] * normals, np.zeros(x.shape[:-1])
        t = x[..., 3] if self.effective_kind == "soft" else np.zeros(x.shape[:-1])
        return x[..., 0:3], t

    def cone_violation(
        self,
        force: FloatArray,
        torsion: FloatArray,
        normals: FloatArray,
        *,
        shrunk: bool = True,
        length_m: float = 1.0,
    ) -> FloatArray:
        """How far each contact wrench lies outside its cone, in force units (0 inside).

        Args:
            force: (..., 3) forces on the object.
            torsion: (...) torsions about the normals, in force units times ``length_m``.
            normals: (..., 3) outward unit normals.
            shrunk: use ``mu/safety``, ``torsion/safety`` (as the optimiser) instead
                of the true coefficients.
            length_m: the length unit of ``torsion``'s moment arm (1 for [N m]).
        """
        kind = self.effective_kind
        mu = self.mu_eff if shrunk else (0.0 if kind == "frictionless" else self.mu)
        gam = (self.torsion_eff_m if shrunk else (self.torsion_m if kind == "soft" else 0.0)) / length_m
        fn = -np.sum(force * normals, axis=-1)
        ft = np.linalg.norm(force + fn[..., None] * normals, axis=-1)
        viol = np.maximum(-fn, 0.0)
        if kind == "soft" and self.limit_surface == "elliptic":
            return np.maximum(viol, np.sqrt((ft / mu) ** 2 + (torsion / gam) ** 2) - fn)
        viol = np.maximum(viol, ft - mu * fn)
        if kind == "soft":
            viol = np.maximum(viol, (np.abs(torsion) - gam * fn) / gam)
        return viol

    def min_squeeze(self, x0: FloatArray, lam: FloatArray, normals: FloatArray, *, length_m: float = 1.0) -> FloatArray:
        """Smallest ``s >= 0`` putting ``x0 + s lam`` in each contact's shrunk cone.

        Closed form per contact (the cone meets the ray in an interval
        ``[s, inf)`` when ``lam`` lies strictly inside it).

        Args:
            x0: (..., n_vars) contact variables.
            lam: (..., n_vars) the squeeze direction (an internal force).
            normals: (..., 3) outward unit normals.
            length_m: the length unit of the torsions' moment arm.

        Returns:
            (...) the smallest ``s``; ``inf`` where no ``s`` works.
        """
        kind = self.effective_kind
        mu, gam = self.mu_eff, self.torsion_eff_m / length_m
        f0, t0 = self.split(x0, normals)
        fl, tl = self.split(lam, normals)
        fn0, fnl = -np.sum(f0 * normals, axis=-1), -np.sum(fl * normals, axis=-1)
        inf = np.full(fn0.shape, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(fn0 >= 0, 0.0, np.where(fnl > 0, -fn0 / fnl, inf))
            if kind == "frictionless":
                return np.asarray(s)
            ft0 = f0 + fn0[..., None] * normals
            ftl = fl + fnl[..., None] * normals
            if kind == "soft" and self.limit_surface == "elliptic":
                wa, wt = 1.0 / mu**2, 1.0 / gam**2
                a = fnl**2 - wa * np.sum(ftl * ftl, -1) - wt * tl**2
                b = 2 * (fn0 * fnl - wa * np.sum(ft0 * ftl, -1) - wt * t0 * tl)
                c = fn0**2 - wa * np.sum(ft0 * ft0, -1) - wt * t0**2
            else:
                a = mu**2 * fnl**2 - np.sum(ftl * ftl, -1)
                b = 2 * (mu**2 * fn0 * fnl - np.sum(ft0 * ftl, -1))
                c = mu**2 * fn0**2 - np.sum(ft0 * ft0, -1)
            disc = b * b - 4 * a * c
            root = np.where(disc >= 0, (-b + np.sqrt(np.maximum(disc, 0.0))) / (2 * a), 0.0)
            s = np.maximum(s, np.where((c >= 0) & (fn0 >= 0), 0.0, np.where(a > 0, np.maximum(root, 0.0), inf)))
            if kind == "soft" and self.limit_surface == "decoupled":
                for sign in (1.0, -1.0):
                    r0, rl = gam * fn0 - sign * t0, gam * fnl - sign * tl
                    s = np.maximum(s, np.where(r0 >= 0, 0.0, np.where(rl > 0, -r0 / rl, inf)))
        return np.asarray(s)

    def friction_margin(self, force: FloatArray, torsion: FloatArray, normals: FloatArray) -> FloatArray:
        """Per-contact friction margin.

        The largest ``k`` in [0, 1] such that the wrench stays in the cone with
        friction ``(1 - k) * mu`` (1 = pure normal push, 0 = on the true cone);
        negative when outside the true (unshrunk) cone.
        """
        fn = -np.sum(force * normals, axis=-1)
        if self.effective_kind == "frictionless":
            return np.where(fn >= 0, 1.0, -1.0)
        ft = np.linalg.norm(force + fn[..., None] * normals, axis=-1)
        use = ft / (self.mu * np.maximum(fn, 1e-300))
        if self.effective_kind == "soft":
            tu = np.abs(torsion) / (self.torsion_m * np.maximum(fn, 1e-300))
            use = np.hypot(use, tu) if self.limit_surface == "elliptic" else np.maximum(use, tu)
        return np.where(fn > 0, 1.0 - use, -1.0)
