"""Stage 1's infeasibility proofs: what mechanics says up front, before any search.

An ``infeasible`` answer says what backs it (:data:`PROOFS`):

* ``analytic``: a fact of mechanics, stated in the answer's message
  (:func:`known_infeasible`): too few frictionless contacts, two hard fingers,
  frictionless contacts on a sphere or on a surface of revolution;
* ``certificate``: a conic infeasibility certificate, verified in numpy, that
  covers every placement of the contacts (:mod:`graspopt.stage1.certificates`);
* ``none``: only the search failed (IPOPT proved every start locally infeasible).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..model.contact import ContactModel
from ..model.options import Stage1Options
from ..objects.shapes import Shape
from ..rotations import cross

FloatArray = NDArray[np.float64]

__all__ = ["PROOFS", "known_infeasible"]

#: what backs an ``infeasible`` answer
PROOFS = ("analytic", "certificate", "none")


def _axisymmetric(shape: Shape, w_ext: FloatArray, fc: bool) -> tuple[str, str] | None:
    """Frictionless forces on a surface of revolution: each meets the axis or parallels it.

    The axes are the surface's, through its centre (wherever the COM is), and the
    moment the one about that centre (``w_ext`` is about the object frame's origin).
    """
    axes = shape.centre_symmetry_axes()
    centre = shape.centre_m
    moment = w_ext[3:] - cross(centre, w_ext[:3])
    # a placed shape's moment about its centre carries the round-off of w_ext's c x F
    lever = float(np.linalg.norm(centre))
    tol = 1e-12 * (lever * float(np.linalg.norm(w_ext[:3])) + float(np.linalg.norm(w_ext[3:]))) if lever else 0.0
    if axes is None:  # every axis through the centre: a sphere
        if fc:
            return "frictionless_sphere", (
                "frictionless forces on a sphere all pass through its centre, so they can never be force closure"
            )
        if np.linalg.norm(moment) > tol:
            return "frictionless_sphere", (
                "frictionless forces on a sphere all pass through its centre, so they cannot resist the moment "
                f"{np.round(moment, 6).tolist()} N m"
            )
        return None
    for axis in axes:
        about = float(axis @ moment)
        what = f"frictionless forces on this {shape.kind}, a surface of revolution about {np.round(axis, 6).tolist()},"
        if fc:
            return "frictionless_axisymmetric", (
                f"{what} all meet its axis or parallel it, so none resists a moment about the axis: never force closure"
            )
        if abs(about) > tol:
            return "frictionless_axisymmetric", (
                f"{what} all meet its axis or parallel it, so they cannot resist the moment of {about:.6g} N m about it"
            )
    return None


def known_infeasible(
    shape: Shape, model: ContactModel, w_ext: FloatArray, options: Stage1Options
) -> tuple[str, str] | None:
    """``(reason_code, reason)`` where mechanics says up front that no contact set exists (proof ``analytic``)."""
    n, kind = options.n_contacts, model.effective_kind
    fc = options.stability == "force_closure"
    if fc and kind == "frictionless" and n < 7:
        return "too_few_contacts", f"frictionless contacts need at least 7 contacts for force closure in 3-D; got {n}"
    if fc and kind == "hard" and n == 2:
        return "two_hard_fingers", (
            "two hard-finger contacts are never force closure: nothing resists a moment about the line through them"
        )
    if kind == "frictionless":
        return _axisymmetric(shape, w_ext, fc)
    return None
