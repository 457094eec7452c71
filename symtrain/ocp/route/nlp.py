"""CasADi rewriting for the route NLP: a log-sum-exp, an SX Function cut down to some of
its outputs or with an input folded in as numbers, and the NLP's oracle and the derivatives
IPOPT calls, compiled to C."""
from __future__ import annotations

import casadi as ca

from symtrain.codegen.cache import Bundle, CompilerMissing, compile_bundle
from symtrain.core.options import CompileOptions

EXPAND = False       # the NLP as MX over the mapped node function: expanding it to SX took 87 s to build


def _ks(x, rho):
    """Log-sum-exp of the vector ``x`` with sharpness ``rho``: >= max(x), by at most
    log(n)/rho.  Shifted by the max, which changes neither its value nor its derivative."""
    m = ca.mmax(x)
    return m + ca.log(ca.sum1(ca.exp(rho * (x - m)))) / rho


def _subset(f: ca.Function, names) -> ca.Function:
    """The SX Function ``f`` with only the outputs ``names`` (the rest of its graph pruned)."""
    ins = [ca.SX.sym(n, f.sparsity_in(k)) for k, n in enumerate(f.name_in())]
    out = f.call(dict(zip(f.name_in(), ins)))
    return ca.Function(f.name(), ins, [out[n] for n in names], list(f.name_in()), list(names))


def folded(f: ca.Function, name: str, value) -> ca.Function:
    """The SX Function ``f`` with its input ``name`` fixed to the numbers ``value``: SX
    propagates them, so what they decide is computed once (the padding entries of the
    track tables, the train's constant masses and resistances): the route's node function
    keeps about a third of its operations, in the virtual machine and in C."""
    i = f.index_in(name)
    ins = [ca.SX.sym(n, f.sparsity_in(k)) for k, n in enumerate(f.name_in()) if k != i]
    args = ins[:i] + [ca.DM(value)] + ins[i:]
    names = [n for k, n in enumerate(f.name_in()) if k != i]
    # equal subexpressions the numbers make (e.g. the same time constant on many vehicles)
    # computed once
    return ca.Function(f.name(), ins, ca.cse(f.call(args)), names, list(f.name_out()))


def nlp_functions(x, p, f, g, exact_hessian: bool, dense_from: int | None = None):
    """The NLP's oracle ``(x, p) -> (f, g)`` and the derivatives IPOPT calls (objective
    gradient, constraint Jacobian with its sparsity, with ``exact_hessian`` the Lagrangian's
    Hessian), generated C through the kernel cache (keyed by their code: one build per
    problem structure, the train's numbers are parameters); returns the oracle, the
    ``nlpsol`` options that hand IPOPT the compiled derivatives, and whether they are
    compiled (without a C compiler: CasADi's virtual machine, as before).

    The rows of ``g`` from ``dense_from`` on (timetable windows: every node position) are
    differentiated on their own: in one Jacobian a dense row defeats the column colouring,
    one forward sweep per node (the test train's route: 426 instructions without a window,
    11,882 and a 34 s build with one; split: 587 and 1.7 s, the same plan)."""
    jac = (ca.vertcat(ca.jacobian(g[:dense_from], x), ca.jacobian(g[dense_from:], x))
           if dense_from is not None and dense_from < g.shape[0] else ca.jacobian(g, x))
    fns = [("nlp", ca.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"])),
           ("nlp_grad_f", ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])),
           ("nlp_jac_g", ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]))]
    if exact_hessian:
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
        H = ca.triu(ca.hessian(lf * f + ca.dot(lg, g), x)[0])
        fns.append(("nlp_hess_l", ca.Function("nlp_hess_l", [x, p, lf, lg], [H], ["x", "p", "lam_f", "lam_g"],
                                              ["hess_gamma_x_x"])))
    base = {"print_time": False}
    try:
        # -O1: evaluated a few hundred times per solve, not per step; -O3 took 2.4x longer
        # to build the 54-vehicle route's functions (33 vs 14 s) for the same solve time
        lib = compile_bundle(Bundle("route NLP", tuple(fns)), CompileOptions().at_level("-O1"))
    except CompilerMissing:
        return fns[0][1], dict(base, expand=EXPAND), False
    ext = {role: lib.external(role) for role, _ in fns}
    opts = {"grad_f": ext["nlp_grad_f"], "jac_g": ext["nlp_jac_g"],
            # the multipliers come from IPOPT; the base class would differentiate the
            # oracle again to recompute them, which a compiled oracle does not offer
            "no_nlp_grad": True, "calc_lam_p": False, "calc_lam_x": False, "calc_f": False, "calc_g": False}
    if exact_hessian:
        opts["hess_lag"] = ext["nlp_hess_l"]
    return ext["nlp"], dict(base, **opts), True
