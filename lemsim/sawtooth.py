"""The saw-tooth softening law of a bond, on plain arrays (docs/model.md §4).

A bond that reaches its tensile threshold ``F_t`` steps down one tooth: its secant stiffness
and its threshold fall along a straight softening line from the elastic limit
``(F_t / k, F_t)`` to zero force, placed so that the teeth dissipate ``F_t w_c / 2`` with
``w_c`` the crack opening (:func:`equivalent_end`); its last tooth breaks it.
:func:`tooth_corner` places the teeth (uniform or geometric), :func:`teeth_of` gives a
bond's threshold and secant stiffness at a tooth, :func:`sawtooth_dissipation` the energy
down the teeth.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from lemsim.lattice import BOND_NAMES
from lemsim.params import FractureParams


def tooth_corner(
    limit: np.ndarray | float, end: np.ndarray | float, x: np.ndarray | float, spacing: str
) -> tuple[np.ndarray, np.ndarray]:
    """Elongation of a tooth's corner on the softening line, and its share of ``F_t``.

    The line runs from ``(limit, 1)`` to ``(end, 0)`` (forces per ``F_t``); ``x = i /
    teeth`` for tooth ``i``. The corner's elongation is ``limit + x (end - limit)`` for
    ``"uniform"`` teeth and ``limit (end / limit)^x`` for ``"geometric"`` ones
    (:attr:`lemsim.params.FractureParams.tooth_spacing`): both ``limit`` at ``x = 0`` and
    ``end`` at ``x = 1``, lengths in the unit of ``limit`` and ``end``. Its share is
    ``(end - delta) / (end - limit)``: ``1 - x`` for uniform teeth, and 1 at tooth 0
    (also for bonds that never soften, whose ``end`` may equal ``limit``).
    """
    if spacing == "uniform":
        return end - (1.0 - x) * (end - limit), 1.0 - x
    if spacing != "geometric":
        allowed = " or ".join(FractureParams.CHOICES["tooth_spacing"])
        raise ValueError(f"tooth_spacing: expected {allowed}, got {spacing!r}")
    delta = limit * (end / limit) ** x
    span = end - limit
    return delta, np.where(x == 0, 1.0, (end - delta) / np.where(span == 0, 1.0, span))


def teeth_of(
    k: np.ndarray,
    f_t: np.ndarray,
    tooth: np.ndarray,
    teeth: int,
    end: np.ndarray | float,
    spacing: str = "uniform",
) -> tuple[np.ndarray, np.ndarray]:
    """Tensile threshold and secant stiffness of bonds at a tooth of the saw-tooth law.

    Tooth ``i`` (``0 ... teeth - 1``) of a bond of stiffness ``k`` and tensile threshold
    ``F_t`` has its corner ``(delta_i, F_i)`` on the teeth's line, from the elastic limit
    ``(F_t / k, F_t)`` to ``(end, 0)``: ``delta_i`` is :func:`tooth_corner`'s at
    ``x = i / teeth``, the threshold ``F_i = F_t (end - delta_i) / (end - F_t / k)``
    (``F_t (1 - i / teeth)`` for uniform teeth) and the secant stiffness ``F_i / delta_i``.
    Tooth 0 is the intact bond (stiffness ``k`` exactly). ``end`` is :func:`equivalent_end`
    of the crack opening.

    Parameters
    ----------
    k, f_t
        Intact stiffnesses (k_m) and tensile thresholds (forces, k_m mean diameters).
    tooth
        Teeth stepped down so far, each below ``teeth``.
    teeth, end
        The number of teeth, and the elongation where the teeth's line reaches zero force
        (mean diameters, above every ``F_t / k``).
    spacing
        :attr:`lemsim.params.FractureParams.tooth_spacing`.

    Returns
    -------
    threshold, secant
        Per bond, the force at which it steps down next, and its stiffness now.
    """
    reach, left = tooth_corner(f_t / k, end, tooth / teeth, spacing)
    threshold = f_t * left
    secant = np.where(tooth == 0, k, threshold / np.where(tooth == 0, 1.0, reach))
    return threshold, secant


def sawtooth_dissipation(limit: float, end: float, teeth: int, spacing: str = "uniform") -> float:
    """Energy one bond dissipates down its teeth at fixed elongation, per unit threshold.

    With the teeth of :func:`teeth_of` between ``(limit, 1)`` and ``(end, 0)`` (limit
    ``F_t / k``; forces per ``F_t``), each step down at ``delta_i`` releases
    ``delta_i^2 (k_i - k_{i+1}) / 2``, the last to ``k_teeth = 0``. In units of ``F_t``
    times the length unit of ``limit`` and ``end``. ``teeth = 1``: ``limit / 2``.
    """
    x = np.arange(teeth + 1) / teeth
    delta, left = tooth_corner(limit, end, x, spacing)
    secant = left / delta
    return float(0.5 * np.sum(delta[:-1] ** 2 * (secant[:-1] - secant[1:])))


def equivalent_end(
    limit: np.ndarray, crack_opening: float, teeth: int, spacing: str = "uniform"
) -> np.ndarray:
    """Where the teeth's line must end for each bond to dissipate ``F_t crack_opening / 2``.

    The teeth of a line ending at the crack opening ``w_c`` dissipate less than the area
    ``F_t w_c / 2`` under it (the saw-tooth cuts corners), and by a fraction that depends
    on ``w_c / limit``, so on the spacing. The end is stretched until
    :func:`sawtooth_dissipation` equals that area: each bond dissipates exactly the
    linear-softening energy at every resolution and for any number of teeth (the energy
    equivalence of sequentially linear analysis). One root per distinct ``limit``.

    Parameters
    ----------
    limit
        Elastic limits ``F_t / k`` (mean diameters), each below ``crack_opening``.
    crack_opening, teeth, spacing
        :class:`lemsim.params.FractureParams` ``crack_opening`` (mean diameters),
        ``teeth`` (>= 2) and ``tooth_spacing``.
    """
    values, where = np.unique(limit, return_inverse=True)
    ends = np.empty(values.size)
    target = 0.5 * crack_opening

    def gap(e: float, lim: float) -> float:
        return sawtooth_dissipation(lim, e, teeth, spacing) - target

    for n, lim in enumerate(values):
        hi = 2.0 * crack_opening
        while gap(hi, lim) < 0.0:
            hi *= 2.0
        ends[n] = brentq(gap, crack_opening, hi, args=(lim,), xtol=1e-15 * hi, rtol=1e-14)
    return ends[where.reshape(np.shape(limit))]


def check_crack_opening(
    fparams: FractureParams,
    limit: np.ndarray,
    softens: np.ndarray,
    cls: np.ndarray,
    spacing: float,
) -> None:
    """Refuse a crack opening ``w_c`` at or below a softening bond's elastic limit ``F_t / k``.

    The message names the parameter that set ``w_c``: ``crack_opening`` or ``crack_strain``.
    """
    w_c = fparams.crack_opening_at(spacing)
    worst = int(np.argmax(np.where(softens, limit, -np.inf)))
    if not (softens[worst] and limit[worst] >= w_c):
        return
    where = f"{BOND_NAMES[cls[worst]]} bonds at the spacing {spacing:.4g}"
    if fparams.crack_opening > 0.0:
        raise ValueError(
            f"crack_opening: expected a length above the elastic limit F_t / k of every bond "
            f"that softens, up to {limit[worst]:.4g} mean diameters here ({where}), got "
            f"{fparams.crack_opening!r} (raise it, or refine the lattice)"
        )
    raise ValueError(
        f"crack_strain: expected a multiple of the spacing above the elastic strain "
        f"F_t / (k a) of every bond that softens, up to {limit[worst] / spacing:.4g} here "
        f"({where}), got {fparams.crack_strain!r} (raise it: the elastic strain does not "
        f"change with the spacing)"
    )
