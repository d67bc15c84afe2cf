"""The observation of one robot: a flat float64 vector of named fields.

In this order (``M`` targets, ``K`` neighbour slots)::

    pose            4   x, y of the axle's centre (m), cos(theta), sin(theta)
    point           2   the controlled point ahead of the axle (m): what the action moves
    kind            2   one-hot: ground (unicycle), aerial (holonomic)
    sensing_radius  1   r_i (m) of (3)
    estimates      4M   the team filter's posterior x+ of each target: px, py, vx, vy
    covariances   10M   its covariance P+ of each target: the upper triangle, row by row
                        (P00 P01 P02 P03 P11 P12 P13 P22 P23 P33)
    neighbours     3K   the other robots whose points are within r_i of this one's,
                        nearest first: dx, dy (their point minus this one's, m), 1;
                        unused slots are 0, 0, 0

Positions are in the arena frame.  The estimates and covariances are the same for every
robot (one team filter, Sec. V-A, whose position marginals are the density the paper's
robots cover).  No field holds anything the robots do not know: the targets' true states
are not observed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: The upper triangle of a 4x4 covariance, row by row (the ``covariances`` field).
_TRIU = np.triu_indices(4)
#: Per-target widths of the target fields.
_STATE, _COV = 4, _TRIU[0].size
_NEIGHBOUR = 3
KINDS = ("ground", "aerial")


@dataclass(frozen=True)
class ObservationLayout:
    """The fields of the observation of ``n_targets`` targets with ``n_neighbours`` slots."""

    n_targets: int
    n_neighbours: int

    @cached_property
    def fields(self) -> tuple[tuple[str, int], ...]:
        """``(name, width)`` of each field, in order."""
        m, k = self.n_targets, self.n_neighbours
        return (
            ("pose", 4),
            ("point", 2),
            ("kind", len(KINDS)),
            ("sensing_radius", 1),
            ("estimates", _STATE * m),
            ("covariances", _COV * m),
            ("neighbours", _NEIGHBOUR * k),
        )

    @cached_property
    def size(self) -> int:
        return sum(w for _, w in self.fields)

    @cached_property
    def _slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, width in self.fields:
            out[name] = slice(start, start + width)
            start += width
        return out

    def slices(self) -> dict[str, slice]:
        """Each field's slice of the vector."""
        return dict(self._slices)

    def field(self, obs: Array, name: str) -> Array:
        """Field ``name`` of an observation ``(size,)`` or of a stack ``(..., size)``, with
        the targets' and the slots' rows split out (``estimates`` ``(..., M, 4)``,
        ``covariances`` ``(..., M, 4, 4)`` rebuilt symmetric, ``neighbours`` ``(..., K, 3)``)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1] != self.size:
            raise ValueError(f"observation must have {self.size} entries, got shape {obs.shape}")
        value = obs[..., self._slices[name]]
        lead = obs.shape[:-1]
        if name == "estimates":
            return value.reshape(*lead, self.n_targets, _STATE)
        if name == "covariances":
            tri = value.reshape(*lead, self.n_targets, _COV)
            full = np.empty((*lead, self.n_targets, 4, 4))
            full[..., _TRIU[0], _TRIU[1]] = tri
            full[..., _TRIU[1], _TRIU[0]] = tri
            return full
        if name == "neighbours":
            return value.reshape(*lead, self.n_neighbours, _NEIGHBOUR)
        return value

    def position_marginals(self, obs: Array) -> tuple[Array, Array]:
        """The posterior's position parts from one observation: means ``(M,2)`` and
        covariances ``(M,2,2)`` (the density the paper's robots cover)."""
        s = self._slices
        means = np.asarray(obs[s["estimates"]], dtype=np.float64).reshape(-1, _STATE)[:, :2]
        tri = np.asarray(obs[s["covariances"]], dtype=np.float64).reshape(-1, _COV)
        covs = np.empty((tri.shape[0], 2, 2))
        covs[:, 0, 0] = tri[:, 0]  # P00
        covs[:, 0, 1] = covs[:, 1, 0] = tri[:, 1]  # P01
        covs[:, 1, 1] = tri[:, 4]  # P11
        return means, covs

    def bounds(self, radii: Sequence[float]) -> tuple[Array, Array]:
        """``low`` and ``high`` ``(size,)`` of every robot's observation (one space for the
        whole team, so that a policy can be shared): unbounded where a value is (positions,
        estimates, covariances), else the field's range over the team (``radii``: the
        robots' sensing radii)."""
        low = np.full(self.size, -np.inf)
        high = np.full(self.size, np.inf)
        s = self.slices()
        low[s["pose"].start + 2 : s["pose"].stop] = -1.0  # cos, sin
        high[s["pose"].start + 2 : s["pose"].stop] = 1.0
        low[s["kind"]], high[s["kind"]] = 0.0, 1.0
        r = float(np.max(radii))
        low[s["sensing_radius"]], high[s["sensing_radius"]] = 0.0, r
        slot_low = np.tile([-r, -r, 0.0], self.n_neighbours)  # dx, dy within the radius; flag
        slot_high = np.tile([r, r, 1.0], self.n_neighbours)
        low[s["neighbours"]], high[s["neighbours"]] = slot_low, slot_high
        return low, high


def kind_codes(kinds: Sequence[str]) -> Array:
    """The ``kind`` field ``(N, 2)`` of robots of ``kinds`` (``"ground"`` or ``"aerial"``)."""
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        raise ValueError(f"robot kinds must be {KINDS}, got {unknown}")
    return np.asarray([[k == kind for kind in KINDS] for k in kinds], dtype=np.float64)


def observe(
    layout: ObservationLayout,
    poses: Array,
    points: Array,
    kinds: Array,
    radii: Array,
    estimates: Array,
    covariances: Array,
    pairs: tuple[Array, Array] | None = None,
) -> Array:
    """Every robot's observation ``(N, size)`` (module docstring).

    Args:
        poses: ``(N,3)`` poses; points: ``(N,2)`` controlled points.
        kinds: ``(N,2)`` the ``kind`` field (:func:`kind_codes`); radii: sensing radii ``(N,)``.
        estimates: ``(M,4)`` posterior means; covariances: ``(M,4,4)`` their covariances.
        pairs: :func:`pairwise` of ``points``, if already computed.
    """
    n, m = points.shape[0], layout.n_targets
    s = layout._slices
    obs = np.empty((n, layout.size))
    pose = obs[:, s["pose"]]
    pose[:, :2] = poses[:, :2]
    pose[:, 2] = np.cos(poses[:, 2])
    pose[:, 3] = np.sin(poses[:, 2])
    obs[:, s["point"]] = points
    obs[:, s["kind"]] = kinds
    r = np.asarray(radii, dtype=np.float64)
    obs[:, s["sensing_radius"]] = r[:, None]
    obs[:, s["estimates"]] = np.asarray(estimates, dtype=np.float64).reshape(1, _STATE * m)
    tri = np.asarray(covariances, dtype=np.float64)[:, _TRIU[0], _TRIU[1]]
    obs[:, s["covariances"]] = tri.reshape(1, _COV * m)
    slots = obs[:, s["neighbours"]].reshape(n, layout.n_neighbours, _NEIGHBOUR)
    neighbour_slots(points, r, slots, pairs)
    return obs


def pairwise(points: Array) -> tuple[Array, Array]:
    """``rel[i, j] = p_j - p_i`` ``(N,N,2)`` and the distances ``(N,N)``, inf on the diagonal."""
    rel = points[None, :, :] - points[:, None, :]
    d = np.hypot(rel[..., 0], rel[..., 1])
    d.flat[:: points.shape[0] + 1] = np.inf
    return rel, d


def neighbour_slots(
    points: Array, radii: Array, out: Array, pairs: tuple[Array, Array] | None = None
) -> Array:
    """Fill ``out`` ``(N, slots, 3)``: for each robot, the others within its radius,
    nearest first (ties by index), as ``dx, dy, 1``; beyond the ones there are, zeros."""
    n, slots = out.shape[:2]
    out[...] = 0.0
    if slots == 0 or n < 2:
        return out
    rel, d = pairwise(points) if pairs is None else pairs
    near = d <= radii[:, None]
    order = np.argsort(np.where(near, d, np.inf), axis=1, kind="stable")[:, :slots]
    rows = np.arange(n)[:, None]
    keep = near[rows, order]
    k = order.shape[1]  # at most n columns (the robot itself is never near)
    out[:, :k, :2] = np.where(keep[..., None], rel[rows, order], 0.0)
    out[:, :k, 2] = keep
    return out
