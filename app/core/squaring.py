"""Squaring a grasp to the object's outline: one geometric step that turns and shifts a rectangle so that its
closing axis meets the outline square on at both contacts.

A parallel gripper holds by friction only where the contact normals lie inside the friction cone around its
closing axis (``antipodal_deg``, :mod:`app.core.strip_profile`). The first step searches a grid of angles and the
forest ranks what it drew, so a candidate on the right object is often a little askew: across a box turned from
the grid's angles, or along a chord of a round section rather than its diameter. At the run's two contacts the
outline's outward normals make signed angles with the closing axis, α_near (the near contact's normal reversed)
and α_far (:attr:`~app.core.strip_profile.StripProfiles.contact_angles_rad`, radians, positive from the axis
towards the image's +y turned with it):

* their mean is a **turn**: two parallel sides seen askew give the same angle at both ends, and turning the axis by
  it meets both square on;
* half their difference, φ, is a **lean**: on a round section both normals lean away from the centre across the
  axis, and shifting the rectangle across it by −(span / 2) · tan φ (pixels, along the across direction
  (−sin a, cos a)) puts it on the diameter. Parallel sides have no lean.

:func:`squared_variants` makes each candidate's variants (the whole step and fractions of it,
:data:`STEP_FRACTIONS`), checked as any candidate is (:mod:`app.core.grasp_checks`), and :func:`best_variants`
keeps, for each parent, the executable variant whose antipodal angle is the smallest and below the parent's;
:func:`squared_checks` does all three for a detector's checked candidates. Nothing here is weighted or learnt: the
step is the outline's own geometry, its fractions fixed. The ranked rectangle and its probability stay; what
changes is the rectangle to execute (the check's ``recentred``) and the checks of it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from app.core.grasp_checks import GraspCheck, GraspChecker
from app.core.rectangles import normalise_angle
from app.core.strip_profile import StripProfiles

#: The fractions of the full step tried, the whole first (it wins a tie): a half step where the whole one goes too
#: far (a diameter wider than the gripper opens, where a shorter chord still fits).
STEP_FRACTIONS = (1.0, 0.5)
#: A step smaller than both of these is not taken: the candidate is square already.
MIN_TURN_RAD = math.radians(1.0)
MIN_SHIFT_PX = 0.5
#: The largest turn taken (radians): past it the contacts face the other pair of sides.
MAX_TURN_RAD = math.radians(45.0)
#: The largest lean taken (radians): near 90° the shift −(span / 2) · tan φ grows without bound.
MAX_LEAN_RAD = math.radians(60.0)


@dataclass(frozen=True, eq=False)
class SquaredVariants:
    """The variants of some candidates: ``params`` (m, 5) rectangles (x, y, angle, opening, jaw; frame pixels),
    ``parents`` (m,) the row of the profiled candidates each came from, ``turn_rad`` (m,) how far each was turned
    and ``shift_px`` (m,) how far it was moved across its parent's closing axis."""

    params: NDArray[np.float64]
    parents: NDArray[np.intp]
    turn_rad: NDArray[np.float64]
    shift_px: NDArray[np.float64]


def squared_variants(profile: StripProfiles) -> SquaredVariants:
    """Each profiled candidate's squared variants (see the module docstring); none for a candidate without both
    contacts' angles, or one already square."""
    angles = profile.contact_angles_rad
    params = profile.params
    both = ~np.isnan(angles).any(axis=1)
    near, far = np.nan_to_num(angles[:, 0]), np.nan_to_num(angles[:, 1])
    turn = np.clip(normalise_angle((near + far) / 2.0), -MAX_TURN_RAD, MAX_TURN_RAD)  # an axis has no direction
    lean = np.clip((far - near) / 2.0, -MAX_LEAN_RAD, MAX_LEAN_RAD)
    shift = -(profile.span_px / 2.0) * np.tan(lean)
    moving = both & ((np.abs(turn) >= MIN_TURN_RAD) | (np.abs(shift) >= MIN_SHIFT_PX))
    rows = np.flatnonzero(moving)
    out, parents, turns, shifts = [], [], [], []
    for fraction in STEP_FRACTIONS:
        moved = params[rows].copy()
        angle = moved[:, 2]
        moved[:, 0] += -fraction * shift[rows] * np.sin(angle)
        moved[:, 1] += fraction * shift[rows] * np.cos(angle)
        moved[:, 2] = normalise_angle(angle + fraction * turn[rows])
        out.append(moved)
        parents.append(rows)
        turns.append(fraction * turn[rows])
        shifts.append(fraction * shift[rows])
    return SquaredVariants(
        params=np.concatenate(out).reshape(-1, 5),
        parents=np.concatenate(parents).astype(np.intp),
        turn_rad=np.concatenate(turns),
        shift_px=np.concatenate(shifts),
    )


def best_variants(
    parent_antipodal_deg: Sequence[float | None],
    variant_antipodal_deg: Sequence[float | None],
    variant_executable: Sequence[bool],
    parents: NDArray[np.intp],
) -> dict[int, int]:
    """``{parent row: variant row}``: for each parent, its executable variant with the smallest antipodal angle,
    when that is below the parent's (the first variant wins a tie, so the whole step before the half). A parent
    without an angle, or whose variants have none, keeps its place."""
    chosen: dict[int, int] = {}
    for index, parent in enumerate(parents.tolist()):
        angle, before = variant_antipodal_deg[index], parent_antipodal_deg[parent]
        if angle is None or before is None or not variant_executable[index] or angle >= before:
            continue
        if parent in chosen:
            best = variant_antipodal_deg[chosen[parent]]
            assert best is not None
            if angle >= best:
                continue
        chosen[parent] = index
    return chosen


def squared_checks(
    checker: GraspChecker, kept: Sequence[int], checks: Mapping[int, GraspCheck]
) -> dict[int, GraspCheck]:
    """``checks`` with those of ``kept`` (executable candidates, keys of ``checks``) replaced by their best squared
    variant's, where one is better (:func:`best_variants`): its ``recentred`` the squared rectangle, re-centred, and
    ``squared_turn_deg`` / ``squared_shift_px`` how far it moved. Needs ``checker`` to check in metres."""
    out = dict(checks)
    rows = list(kept)
    if not rows:
        return out
    base = np.array([checks[i].recentred for i in rows], dtype=np.float64)
    variants = squared_variants(checker.profiles(base))
    if variants.params.shape[0] == 0:
        return out
    tried = checker.check(variants.params).checks
    chosen = best_variants(
        [checks[i].antipodal_deg for i in rows],
        [c.antipodal_deg for c in tried],
        [c.vetoed is None for c in tried],
        variants.parents,
    )
    for parent, index in chosen.items():
        out[rows[parent]] = replace(
            tried[index],
            squared_turn_deg=math.degrees(float(variants.turn_rad[index])),
            squared_shift_px=float(variants.shift_px[index]),
        )
    return out
