"""The recorded outputs of a run: one list with what each quantity is and its unit.

The model builds its output :class:`~symtrain.core.layout.Layout` from :data:`OUTPUTS`,
the input check validates ``simulation.outputs`` against it and results carry its units.
"""
from __future__ import annotations

from dataclasses import dataclass


STANDSTILL = 0.01   # [m/s] every vehicle slower than this: the train stands (stop_when_stopped,
                    # the stopping distance, a sensitivity run ending at rest)


@dataclass(frozen=True)
class Output:
    name: str
    per: str      # vehicle | coupler | locomotive | wheelset (axles x locomotives) | train
    unit: str
    doc: str


OUTPUTS: tuple[Output, ...] = (
    Output("x", "vehicle", "m", "vehicle centre position along the track"),
    Output("v", "vehicle", "m/s", "vehicle speed"),
    Output("delta", "coupler", "m", "coupling deflection (0: buffers touching; > 0 extension)"),
    Output("F", "coupler", "N", "coupler force, positive in tension"),
    Output("p_bc", "vehicle", "Pa", "brake-cylinder gauge pressure"),
    Output("p_bp", "vehicle", "Pa", "brake-pipe gauge pressure"),
    Output("F_B", "vehicle", "N", "tread-brake retarding force (magnitude)"),
    Output("F_dem", "locomotive", "N", "rim effort demanded (+ traction, - electric brake)"),
    Output("F_creep", "locomotive", "N", "creep force of all wheelsets on the body"),
    Output("slip", "wheelset", "m/s", "slip velocity r omega - v of each wheelset"),
    Output("u", "train", "1", "driver command in [-1, 1] (+ traction, - electric brake)"),
    Output("v_ref", "train", "m/s", "the driver's target speed"),
)
NAMES = tuple(o.name for o in OUTPUTS)
ALWAYS_KEPT = ("x", "v", "F", "v_ref", "p_bc", "p_bp")   # summaries and plots need these
UNITS = {o.name: o.unit for o in OUTPUTS}
PER = {o.name: o.per for o in OUTPUTS}
