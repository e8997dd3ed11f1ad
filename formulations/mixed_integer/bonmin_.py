"""The MINLP through CasADi + Bonmin: linear rows from CVXPY's canonical form, ``c^2 <= b``."""

from __future__ import annotations

import contextlib
import os
import sys
import time as _time
from collections.abc import Iterator
from typing import Any

import cvxpy as cp
import numpy as np

from ..plan import PlanStatus
from .model import LinearForm, MIModel, build_model, linear_form
from .results import Raw


def solve_bonmin(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> Raw:
    """The MINLP through CasADi + Bonmin: linear rows from :func:`linear_form`, ``c^2 <= b``."""
    import casadi as ca

    form = linear_form(model)
    core, grid = model.core, model.grid
    cb, cc, cz = form.cols(core.b), form.cols(core.c), form.cols(model.z)
    x = ca.MX.sym("x", form.n)
    c = x[cc.tolist()]
    t_expr = ca.sum1(ca.DM(2.0 * grid.dxi) / (c[:-1] + c[1:]))
    f = t_expr
    if model.w is not None:
        f = f + model.switch_cost * ca.sum1(x[form.cols(model.w).tolist()])
    rows = []
    lbg, ubg = [], []
    if form.A.shape[0]:
        rows.append(ca.mtimes(ca.DM(form.A.tocsc()), x))
        lbg.append(form.b)
        ubg.append(form.b)
    if form.G.shape[0]:
        rows.append(ca.mtimes(ca.DM(form.G.tocsc()), x))
        lbg.append(np.full(form.G.shape[0], -np.inf))
        ubg.append(form.h)
    rows.append(c * c - x[cb.tolist()])  # convex c_k^2 <= b_k (the hypograph c <= sqrt(b))
    lbg.append(np.full(len(cc), -np.inf))
    ubg.append(np.zeros(len(cc)))
    lbx = form.lb.copy()
    ubx = form.ub.copy()
    lbx[cz] = np.maximum(lbx[cz], 0.0)
    ubx[cz] = np.minimum(ubx[cz], 1.0)
    discrete = np.zeros(form.n, dtype=bool)
    discrete[cz] = True
    # Start from the relaxation (interior-ish, c > 0 where b > 0): Bonmin's NLPs need it.
    x0 = _relaxation_start(model, form)
    bonmin_opts: dict[str, Any] = {"allowable_fraction_gap": float(gap), "algorithm": "B-BB",
                                   "bb_log_level": 0, "nlp_log_level": 0, "sb": "yes",
                                   "integer_tolerance": 1e-6}
    if time_limit is not None:
        bonmin_opts["time_limit"] = float(time_limit)
    opts: dict[str, Any] = {"discrete": discrete.tolist(), "print_time": False,
                            "bonmin": bonmin_opts}
    solver = ca.nlpsol("mi_bonmin", "bonmin", {"x": x, "f": f, "g": ca.vertcat(*rows)}, opts)
    t0 = _time.perf_counter()
    try:
        with _quiet_stdout():
            sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    except RuntimeError as exc:
        return Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    elapsed = _time.perf_counter() - t0
    stats = solver.stats()
    rs = str(stats.get("return_status", ""))
    xv = np.asarray(sol["x"]).ravel()
    found = stats.get("success", False) or rs in ("SUCCESS", "LIMIT_EXCEEDED")
    if rs == "SUCCESS":
        status = PlanStatus.SUCCESS
    elif rs == "INFEASIBLE":
        status = PlanStatus.INFEASIBLE
    elif "LIMIT" in rs or (time_limit is not None and elapsed >= 0.95 * time_limit):
        status = PlanStatus.TIME_LIMIT
    else:
        status = PlanStatus.SOLVER_ERROR
    if not found or not np.all(np.isfinite(xv)):
        return Raw(status if status is not PlanStatus.SUCCESS else PlanStatus.SOLVER_ERROR,
                    solver_status=rs, solve_time=elapsed)
    zv = np.round(xv[cz])
    return Raw(status, xv[cb], zv, objective=float(sol["f"]), bound=None, nodes=None,
                solver_status=rs, solve_time=elapsed)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence stdout (Bonmin prints its node log whatever its log levels say),
    so that ``mctopp plan --json`` stays one JSON object.

    Both levels: the C file descriptor 1 and Python's ``sys.stdout`` (CasADi
    routes solver output through ``sys.stdout`` when it is not the terminal's,
    e.g. under pytest's capture).
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            with contextlib.redirect_stdout(null):
                yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _relaxation_start(model: MIModel, form: LinearForm) -> np.ndarray:
    """Primal start for Bonmin: the relaxation's solution, or a crude guess."""
    relaxed = build_model(model.scenario, model.grid, switch_cost=model.switch_cost,
                          min_dwell=0.0, formulation=model.formulation, relaxed=True)
    x0 = np.zeros(form.n)
    try:
        cp.Problem(cp.Minimize(relaxed.objective), relaxed.constraints).solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return x0
    if relaxed.core.b.value is None:
        return x0
    # Same variable order: the two models are built by the same code.
    rel_vars = [relaxed.core.b, relaxed.core.a, relaxed.core.c, relaxed.z]
    mi_vars = [model.core.b, model.core.a, model.core.c, model.z]
    for rv, mv in zip(rel_vars, mi_vars, strict=True):
        if rv.value is not None and mv.id in form.offsets:
            x0[form.cols(mv)] = np.ravel(rv.value, order="F")
    for rv, mv in zip(relaxed.extra_vars, model.extra_vars, strict=True):
        if isinstance(rv, cp.Variable) and rv.value is not None and mv.id in form.offsets:
            x0[form.cols(mv)] = np.ravel(rv.value, order="F")
    return x0
