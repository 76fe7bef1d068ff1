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
_EDGE_FIRST = _NAMES.index("edge.000")
_TRANSPOSED = np.array(
    [_NAMES.index(f"texture.{n[10:12]}{n[8:10]}") if n.startswith("texture.") else i for i, n in enumerate(_NAMES)]
)
_EDGE_STEP_DEG = EDGE_ANGLES_DEG[1] - EDGE_ANGLES_DEG[0]


def rectangle_channels(angle_rad: ArrayLike) -> NDArray[np.intp]:
    """For rectangle angles (n,) radians: (n, 20) indices of the image-frame channel read as each rectangle-frame
    channel (:func:`app.core.features.maps.channel_names` order)."""
    angles = np.atleast_1d(np.asarray(angle_rad, dtype=np.float64))
    phi_deg = np.degrees(angles) - 90.0
    channels = np.broadcast_to(np.arange(N_CHANNELS), (angles.size, N_CHANNELS)).copy()
    quarter_turned = np.abs(((phi_deg + 90.0) % 180.0) - 90.0) > 45.0
    channels[quarter_turned, : len(_NAMES)] = _TRANSPOSED
    shift = np.rint(phi_deg / _EDGE_STEP_DEG).astype(np.intp)
    n_edges = len(EDGE_ANGLES_DEG)
    channels[:, _EDGE_FIRST : _EDGE_FIRST + n_edges] = (
        _EDGE_FIRST + (np.arange(n_edges)[None, :] + shift[:, None]) % n_edges
    )
    return channels
