"""The controller variants a study compares: named settings of the controller's flags.

Each variant is data: the values it gives the ``[controller]`` flags of a scenario
(:class:`controllers.config.ControllerConfig`). ``controllers.config`` resolves a
``variant = "..."`` field, and :func:`controllers.config.with_variant` applies one to a
loaded scenario. The flags:

- ``neumann_terms``: N_l in (39); with 0 the Jacobian dc/dp (29) is not used;
- ``centroid_rate``: the feed-forward dc/dt (38) in (39);
- ``equal_weights``: every robot gets the same weight in (16), the team's mean
  ``f_pc(r)``: ordinary Voronoi cells;
- ``zones_for_all``: every robot keeps out of every zone any robot of the scenario keeps
  out of (the hill), instead of each robot its own safe zone (6)-(7).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class Variant:
    """One controller variant: a one-line description and its flag values."""

    description: str
    neumann_terms: int = 1
    centroid_rate: bool = True
    equal_weights: bool = False
    zones_for_all: bool = False

    def flags(self) -> dict[str, int | bool]:
        """The ``[controller]`` fields this variant sets."""
        return {name: getattr(self, name) for name in VARIANT_FLAGS}


#: The ``[controller]`` fields a variant sets.
VARIANT_FLAGS = ("neumann_terms", "centroid_rate", "equal_weights", "zones_for_all")

#: The name of a scenario whose flags match no variant.
CUSTOM = "custom"

VARIANTS: MappingProxyType[str, Variant] = MappingProxyType(
    {
        "paper": Variant(
            "the paper's controller: MW-Voronoi weights f_pc(r) (16), dc/dp through the "
            "Neumann series with N_l = 1 and the dc/dt feed-forward (38) in (39)"
        ),
        "neumann0": Variant("(39) with N_l = 0: drops the dc/dp terms (29)", neumann_terms=0),
        "neumann2": Variant("(39) with N_l = 2: adds the (dc/dp)^2 term", neumann_terms=2),
        "no-feedforward": Variant("(39) without the dc/dt term (38)", centroid_rate=False),
        "lloyd": Variant(
            "kappa (c - p) alone: (39) without dc/dp (29) and without dc/dt (38)",
            neumann_terms=0,
            centroid_rate=False,
        ),
        "homogeneous": Variant(
            "equal weights in (16) (ordinary Voronoi cells, the team's mean f_pc(r)); "
            "everything else as paper",
            equal_weights=True,
        ),
        "no-heterogeneous-zones": Variant(
            "every robot keeps off every robot's zone (the hill): no per-robot safe zones "
            "in (6)-(7)",
            zones_for_all=True,
        ),
    }
)


def variant_of(flags: dict[str, int | bool]) -> str:
    """The name of the variant whose flags are ``flags``, or :data:`CUSTOM`."""
    for name, variant in VARIANTS.items():
        if variant.flags() == {k: flags[k] for k in VARIANT_FLAGS}:
            return name
    return CUSTOM
