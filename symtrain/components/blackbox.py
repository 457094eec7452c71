"""Black-box components: a law that is somebody else's compiled C function.

A supplier delivers a shared library exporting one function with CasADi's external
function interface (``int f(const double** arg, double** res, long long* iw, double* w,
int mem)`` with ``f_n_in``, ``f_n_out``, ``f_sparsity_in``, ``f_sparsity_out``, ``f_work``,
``f_checkout``, ``f_release``, ``f_incref``, ``f_decref``; a file written by CasADi's code
generator has them all).  :func:`external_coupler` makes a coupler kind from it: the
parameters, states and packing are declared in Python as for any coupler (here taken from
``like``), the law is the library's.  The model calls it like any mapped component; the
compiled kernel, the stepping library and the FMU link the library (its bytes are part of
the kernel key), and an FMU carries it in ``binaries/``.

The exact/smooth switch cannot reach inside a black box: the supplier's law is used as
delivered in both variants.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca

from symtrain.components._law import Law
from symtrain.components.base import Coupler, register_coupler
from symtrain.core.options import Smoothing


def external_coupler(kind: str, symbol: str, library, like: type[Coupler]) -> type[Coupler]:
    """Register and return coupler kind ``kind`` whose law is ``symbol`` in ``library``.

    The function must have ``like``'s signature: inputs (delta [m], ddelta [m/s],
    s [len(STATES)], p [len(RUNTIME)]) and outputs (F [N], s_dot), in this order.
    """
    library = Path(library).resolve()
    if not library.is_file():
        raise FileNotFoundError(f"black-box library {library} not found")
    ext = ca.external(symbol, str(library))
    template = like.function(Law(Smoothing()))
    for i in range(template.n_in()):
        if ext.sparsity_in(i).shape != template.sparsity_in(i).shape:
            raise ValueError(f"{symbol}: input {i} has shape {ext.sparsity_in(i).shape}, "
                             f"{like.__name__} needs {template.sparsity_in(i).shape}")
    if ext.n_in() != template.n_in() or ext.n_out() != template.n_out():
        raise ValueError(f"{symbol}: expected {template.n_in()} inputs and {template.n_out()} outputs")

    def function(cls, law):
        ins = [ca.MX.sym(n, template.sparsity_in(i)) for i, n in enumerate(template.name_in())]
        return ca.Function(kind, ins, ext.call(ins), template.name_in(), template.name_out())

    cls = type(f"External_{kind}", (like,), {
        "KIND": kind, "__doc__": f"{like.__name__}'s parameters with the law {symbol} of {library.name}.",
        "function": classmethod(function), "LINK": (library,)})
    return register_coupler(cls)
