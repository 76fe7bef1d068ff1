"""How the oriented channels turn with a rectangle: the channel permutation into the rectangle's frame.

Jiang et al. rotate the image so that the gripper closes vertically and filter the rotated image. We filter the
frame once and, for a rectangle at angle ``a``, read each oriented channel from the image channel that plays its
role in the rectangle's frame. The rectangle frame is the image turned by φ = a − 90° (its +y is the closing
direction), so:

* **edges** — rectangle-frame ``edge.β`` is image ``edge.(β + φ)``; the six masks are 30° apart, so this is exact
  when φ is a multiple of 30° and otherwise uses the nearest multiple (at most 15° off; the search's angles are
  multiples of its step, and a 30° step makes it exact);
* **texture** — a quarter turn swaps each Laws mask with its transpose (``L3E3`` ↔ ``E3L3`` …; the energies are
  absolute values, so the sign flips of E3 do not matter); for φ nearer ±90° than 0° the transposed channel is read;
* **colour** and the **cloud cues** do not depend on orientation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.core.features.image_filters import EDGE_ANGLES_DEG, filter_names
from app.core.features.maps import N_CHANNELS

_NAMES = filter_names()
_EDGE_STEP_DEG = EDGE_ANGLES_DEG[1] - EDGE_ANGLES_DEG[0]
#: Channel indices of the six edge filters, in angle order.
EDGE_CHANNELS: tuple[int, ...] = tuple(_NAMES.index(f"edge.{a:03d}") for a in EDGE_ANGLES_DEG)
#: For each image channel, its transpose under a quarter turn (itself for all but the asymmetric textures).
TRANSPOSED: NDArray[np.intp] = np.array(
    [_NAMES.index(f"texture.{n[10:12]}{n[8:10]}") if n.startswith("texture.") else i for i, n in enumerate(_NAMES)]
)
#: The texture channels that a quarter turn exchanges (L3E3, E3L3, …).
TURNING_TEXTURES: tuple[int, ...] = tuple(int(i) for i in np.flatnonzero(np.arange(len(_NAMES)) != TRANSPOSED))


def edge_shift(angle_rad: ArrayLike) -> NDArray[np.intp]:
    """The cyclic shift k (0…5) such that rectangle-frame edge j reads image edge (j + k) mod 6."""
    phi_deg = np.degrees(np.asarray(angle_rad, dtype=np.float64)) - 90.0
    return np.rint(phi_deg / _EDGE_STEP_DEG).astype(np.intp) % len(EDGE_CHANNELS)


def quarter_turned(angle_rad: ArrayLike) -> NDArray[np.bool_]:
    """Whether the rectangle frame is nearer a quarter turn of the image than no turn (textures transpose)."""
    phi_deg = np.degrees(np.asarray(angle_rad, dtype=np.float64)) - 90.0
    return np.abs(((phi_deg + 90.0) % 180.0) - 90.0) > 45.0


def rectangle_channels(angle_rad: ArrayLike) -> NDArray[np.intp]:
    """For rectangle angles (n,) radians: (n, 20) indices of the image-frame channel read as each rectangle-frame
    channel (:func:`app.core.features.maps.channel_names` order)."""
    angles = np.atleast_1d(np.asarray(angle_rad, dtype=np.float64))
    channels = np.broadcast_to(np.arange(N_CHANNELS), (angles.size, N_CHANNELS)).copy()
    channels[quarter_turned(angles), : len(_NAMES)] = TRANSPOSED
    n_edges = len(EDGE_CHANNELS)
    first = EDGE_CHANNELS[0]
    channels[:, first : first + n_edges] = first + (np.arange(n_edges)[None, :] + edge_shift(angles)[:, None]) % n_edges
    return channels
