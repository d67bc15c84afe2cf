"""A run's per-step records, whatever produced them.

:class:`RunLog` is filled by ``hetcov run`` (:func:`robotarium_shim.app.experiment.run_experiment`),
by the exported Robotarium submission (``main.py`` through
:mod:`robotarium_shim.app.run_files`) and rebuilt from saved arrays (``trajectory.npz``,
the files the Robotarium returns) by :meth:`RunLog.from_arrays`; the metrics
(:mod:`robotarium_shim.app.metrics`) and the figures take it whatever produced it.

This module is copied into the Robotarium export (``hetcov_runlog.py``): it imports only
numpy and the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Width of ``filter_status`` in the saved arrays ("recovering" has 10 characters).
STATUS_WIDTH = 10


@dataclass
class RunLog:
    """Per-step records of a run (lists of arrays, stacked on save).

    ``loop_time`` is recorded by the exported submission only: the seconds its loop spent
    between two ``step()`` calls (what stretches an iteration on the Robotarium).
    """

    poses: list[Array] = field(default_factory=list)
    points: list[Array] = field(default_factory=list)
    truth: list[Array] = field(default_factory=list)
    estimates: list[Array] = field(default_factory=list)
    covariances: list[Array] = field(default_factory=list)
    measured: list[NDArray[np.bool_]] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    centroids: list[Array] = field(default_factory=list)
    u_nominal: list[Array] = field(default_factory=list)
    u_safe: list[Array] = field(default_factory=list)
    commands: list[Array] = field(default_factory=list)
    filter_status: list[str] = field(default_factory=list)
    zone_active: list[NDArray[np.bool_]] = field(default_factory=list)
    arena_active: list[NDArray[np.bool_]] = field(default_factory=list)
    pair_active: list[NDArray[np.bool_]] = field(default_factory=list)
    step_time: list[float] = field(default_factory=list)
    loop_time: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.cost)

    def record(
        self, poses: Array, truth: Array, estimates, measurements, out_k, cost: float
    ) -> None:
        """Append one step: the poses it started from, the true target states, the filter's
        posteriors, who measured whom, what the controller produced (``StepOutput``) and
        the cost (17) (:func:`robotarium_shim.app.metrics.sensing_cost`)."""
        n = poses.shape[0]
        self.poses.append(poses)
        self.points.append(out_k.points)
        self.truth.append(truth)
        self.estimates.append(np.array([e.x for e in estimates]))
        self.covariances.append(np.array([e.P for e in estimates]))
        measured = np.zeros((len(estimates), n), dtype=bool)
        for m in measurements:
            measured[m.target, m.robot] = True
        self.measured.append(measured)
        self.cost.append(float(cost))
        self.centroids.append(out_k.coverage.centroids)
        self.u_nominal.append(out_k.u_nominal)
        self.u_safe.append(out_k.u_safe)
        self.commands.append(out_k.commands)
        self.filter_status.append(out_k.safety.status)
        active = out_k.safety.active
        none = np.zeros(n, dtype=bool)
        self.zone_active.append(none if active is None else active.zone)
        self.arena_active.append(none if active is None else active.arena)
        self.pair_active.append(none if active is None else active.pair)

    def arrays(self, start: int = 0, stop: int | None = None) -> dict[str, Array]:
        """The records of steps ``start`` to ``stop`` (default: all) stacked, one array per
        field (empty fields left out; the status as fixed-width text, so that no array
        needs pickle)."""
        out: dict[str, Array] = {}
        for name, values in self.__dict__.items():
            if name == "filter_status":
                out[name] = np.array(values[start:stop], dtype=f"U{STATUS_WIDTH}")
            elif values:
                out[name] = np.asarray(values[start:stop])
        return out

    @classmethod
    def from_arrays(
        cls, arrays: Mapping[str, np.ndarray] | np.ndarray, steps: int | None = None
    ) -> RunLog:
        """The log of saved arrays (``trajectory.npz``; or a structured array, one record
        per step, as the Robotarium returns them), its first ``steps`` steps (default:
        all).  Fields missing from ``arrays`` stay empty."""
        log = cls()
        names = arrays.dtype.names or () if isinstance(arrays, np.ndarray) else tuple(arrays)
        for f in fields(cls):
            if f.name in names:
                values = np.asarray(arrays[f.name])[:steps]
                if f.name == "filter_status":
                    setattr(log, f.name, [str(s) for s in values])
                elif values.ndim == 1:
                    setattr(log, f.name, [float(v) for v in values])
                else:
                    setattr(log, f.name, list(values))
        return log
