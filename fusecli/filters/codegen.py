"""Generate, cache and import the compiled kernel module of one (model, sensors, filter) set.

numba caches a function on disk only when everything it calls is a module-level global (a
jitted function passed as an argument is recompiled in every process). So the event loops
(``kf_loop.py``, ``pf_loop.py``: ordinary source) call the per-model parts through the names
of ``dispatch``, and for each combination a module is written that is the loop's text
verbatim followed by those names' definitions: one ``if slot == k`` branch per motion model
or sensor of the set, calling its ``f``, ``jac``, ``A``, ``Bw``, ``h``, ``H`` (imported from
``kernels.f.py_func.__module__`` etc.), ``@njit(cache=True)`` everywhere. The file is named
by a hash of its text, which embeds a digest of the filter library and model sources
(numba's cache only watches the file of the function itself), and lives in
``$FUSE_CACHE_DIR`` or ``$XDG_CACHE_HOME/fuse/kernels`` or ``~/.cache/fuse/kernels``.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType

from fusecli.filters import dispatch

_FILTER_DIR = Path(__file__).resolve().parent
_LIB_FILES = ("kf_loop.py", "pf_loop.py", "dispatch.py", "records.py", "ekf.py", "ukf.py",
              "pf.py", "linalg.py", "manifold.py", "process.py", "loop.py", "codegen.py")
_LOOPS = {"ekf": "kf_loop.py", "ukf": "kf_loop.py", "pf": "pf_loop.py"}
_loaded: dict[str, ModuleType] = {}
_deps_digest: str | None = None


def cache_dir() -> Path:
    """Directory of the generated kernel modules (created on demand)."""
    env = os.environ.get("FUSE_CACHE_DIR")
    if env:
        base = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "fuse" / "kernels"
    base.mkdir(parents=True, exist_ok=True)
    return base


def _deps() -> str:
    """Digest of the sources the generated code depends on (library and model library)."""
    global _deps_digest
    if _deps_digest is None:
        h = hashlib.sha256()
        files = [_FILTER_DIR / f for f in _LIB_FILES]
        files += sorted((_FILTER_DIR.parent / "models").rglob("*.py"))
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
        _deps_digest = h.hexdigest()[:16]
    return _deps_digest


def _ref(fn: Callable[..., object]) -> tuple[str, str]:
    py = getattr(fn, "py_func", fn)
    return py.__module__, py.__name__


MotionSet = tuple[Callable[..., object], Callable[..., object], Callable[..., object],
                  Callable[..., object]]
SensorSet = tuple[Callable[..., object], Callable[..., object]]


class _Imports:
    """The generated section's import lines, and lookups of a kernel's in-place variants."""

    def __init__(self) -> None:
        self.lines = ["from fusecli.filters import linalg as _la",
                      "from fusecli.filters import pf as _pf",
                      "from fusecli.models.sampling import zoh_nb as _zoh"]

    def kernel(self, fn: Callable[..., object], alias: str) -> str:
        """Import a kernel under ``alias``; returns the alias."""
        mod, name = _ref(fn)
        self.lines.append(f"from {mod} import {name} as {alias}")
        return alias

    def variant(self, fn: Callable[..., object], suffix: str, alias: str) -> str | None:
        """Import ``<fn><suffix>`` (an in-place variant) under ``alias`` if the model has it."""
        mod, name = _ref(fn)
        module = sys.modules.get(mod) or importlib.import_module(mod)
        if getattr(module, name + suffix, None) is None:
            return None
        self.lines.append(f"from {mod} import {name + suffix} as {alias}")
        return alias


#: per dispatch name: what a slot without a branch (or a kind that never calls it) does —
#: NaN outputs, so a bad slot stops the loop with ``loop.ERR_NONFINITE`` instead of reusing
#: stale arrays
_OTHERWISE = {
    "propagate": "out[:] = np.nan",
    "propagate_points": "out[:] = np.nan",
    "propagate_particles": "X[:] = np.nan",
    "linearize": "A[:] = np.nan\nBw[:] = np.nan\nF[:] = np.nan",
    "error_state": "return False",
    "measure": "yhat[:] = np.nan\nH[:] = np.nan",
    "measure_points": "Y[:] = np.nan",
}
#: the names the generated tail may bind that the loop's text binds too (the stubs it
#: replaces, and the same modules under the same names)
_SHARED = frozenset(_OTHERWISE) | {"IS_EKF", "np", "njit", "_la", "_pf", "_pr"}


def _function(name: str, branches: Sequence[str]) -> str:
    """``@njit def name(<the stub's parameters>):`` with one ``if slot == k`` block per branch
    (a branch: its lines) and ``_OTHERWISE[name]`` for any other slot."""
    params = list(inspect.signature(getattr(dispatch, name)).parameters)
    doc = " ".join((inspect.getdoc(getattr(dispatch, name)) or "").split("\n\n")[0].split())
    lines = ["", "", "@njit(cache=True)", f"def {name}({', '.join(params)}):", f'    """{doc}"""']
    for k, body in enumerate(branches):
        lines.append(f"    {'elif' if k else 'if'} {params[0]} == {k}:")
        lines += ["        " + line for line in body.split("\n")]
    ind = "        " if branches else "    "
    if branches:
        lines.append("    else:")
    lines += [ind + line for line in _OTHERWISE[name].split("\n")]
    return "\n".join(lines)


def _motion_branches(kind: str, motions: Sequence[MotionSet], imp: _Imports
                     ) -> dict[str, list[str]]:
    """The branches of the motion dispatch functions (see ``dispatch``) for filter ``kind``."""
    prop, lin, err = [], [], []
    for k, (f, jac, A, Bw) in enumerate(motions):
        fk, jk, ak, bk = (imp.kernel(fn, f"{a}{k}") for fn, a in
                          zip((f, jac, A, Bw), ("_f", "_jac", "_A", "_Bw"), strict=True))
        fi = imp.variant(f, "_into", f"_fi{k}")

        def fcall(xin: str, xout: str, fi: str | None = fi, fk: str = fk) -> str:
            if fi is not None:
                return f"{fi}({xin}, u, w, T, p, {xout})"
            return f"_la.copy1({xout}, {fk}({xin}, u, w, T, p))"

        rows = imp.variant(f, "_rows_into", f"_fri{k}") if kind != "ekf" else None
        if kind == "ekf":
            prop.append(fcall("x", "out"))
        elif kind == "ukf":
            prop.append(f"{rows}(chi, u, w, T, p, out)" if rows else
                        f"for i in range(chi.shape[0]):\n    {fcall('chi[i]', 'out[i]')}")
        elif rows:  # all particles in one call, then the noise
            prop.append(f"_pf.randn_zig(rng, Z)\n{rows}(X, u, w, T, p, Xb)\n"
                        "_pf.add_noise_rows(Xb, Lq, Z, X)")
        else:
            prop.append("_pf.randn_zig(rng, Z)\nn = X.shape[1]\nfor i in range(X.shape[0]):\n"
                        f"    {fcall('X[i]', 'xn')}\n"
                        "    _pf.add_noise(xn, Lq, Z[i * n:(i + 1) * n], X[i])")
        ai = imp.variant(A, "_into", f"_Ai{k}")
        bi = imp.variant(Bw, "_into", f"_Bwi{k}")
        ji = imp.variant(jac, "_F_into", f"_jaci{k}")
        acall = f"{ai}(x, u, p, A)" if ai else f"_la.copy2(A, {ak}(x, u, p))"
        bcall = f"{bi}(x, u, p, Bw)" if bi else f"_la.copy2(Bw, {bk}(x, u, p))"
        fjac = f"{ji}(x, u, T, p, F)" if ji else f"_la.copy2(F, {jk}(x, u, T, p)[0])"
        lin.append(f"if need_A:\n    {acall}\n{bcall}\nif need_F:\n"
                   f"    if route == _pr.ROUTE_ZOH:\n"
                   f"        Fz, _Gz = _zoh(A, Bw, T)\n        _la.copy2(F, Fz)\n"
                   f"    else:\n        {fjac}")
        if kind == "ekf":  # the model's own error-state F_e and Q_e (models with a quaternion)
            fe = imp.variant(jac, "_Fe_into", f"_jacei{k}")
            qe = imp.variant(Bw, "_Qe_into", f"_Qei{k}") if fe else None
            err.append(f"return {fe}(x, u, T, p, Fe) and {qe}(x, u, T, p, q, Qe)"
                       if fe and qe else "return False")
    prop_name = {"ekf": "propagate", "ukf": "propagate_points", "pf": "propagate_particles"}
    out = {prop_name[kind]: prop, "linearize": lin}
    if kind == "ekf":
        out["error_state"] = err
    return out


def _sensor_branches(kind: str, sensors: Sequence[SensorSet], imp: _Imports
                     ) -> dict[str, list[str]]:
    """The branches of the sensor dispatch function for filter ``kind``."""
    one, rows = [], []
    for k, (h, H) in enumerate(sensors):
        hk, Hk = imp.kernel(h, f"_h{k}"), imp.kernel(H, f"_H{k}")
        hi = imp.variant(h, "_into", f"_hi{k}")
        if kind == "ekf":
            Hi = imp.variant(H, "_into", f"_Hi{k}")
            one.append((f"{hi}(x, idx, p, yhat)" if hi else
                        f"_la.copy1(yhat, {hk}(x, idx, p))") + "\n" +
                       (f"{Hi}(x, idx, p, H)" if Hi else f"_la.copy2(H, {Hk}(x, idx, p))"))
        else:
            call = (f"{hi}(X[i], idx, p, Y[i])" if hi else
                    f"_la.copy1(Y[i], {hk}(X[i], idx, p))")
            rows.append(f"for i in range(X.shape[0]):\n    {call}")
    return {"measure": one} if kind == "ekf" else {"measure_points": rows}


def _top_level_names(text: str) -> set[str]:
    """Names a module's text binds at its top level (imports, defs, assignments)."""
    names: set[str] = set()
    for node in ast.parse(text).body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {t.id for t in targets if isinstance(t, ast.Name)}
    return names


def source(kind: str, motions: Sequence[MotionSet], sensors: Sequence[SensorSet]) -> str:
    """Text of the generated module for filter ``kind`` over a set of models and sensors.

    The loop's own source (``kf_loop.py`` for the EKF and UKF, ``pf_loop.py``) verbatim (so
    a numba error's line number is the loop file's), then every ``dispatch`` name defined
    for this set (parameters: the stub's): ``motions[k]`` = (f, jac, A, Bw) of motion slot
    k, ``sensors[k]`` = (h, H) of sensor slot k (the runner maps each binding to its slot);
    the names this kind does not call get only the ``_OTHERWISE`` body. A kernel's in-place
    variant (``<f>_into``, ``<jac>_F_into``, ``<A>_into``, ``<Bw>_into``, ``<h>_into``,
    ``<H>_into`` in the same module) is called when it exists; otherwise the allocating
    kernel's result is copied into the preallocated array. The PF (all particles) and the
    UKF (all sigma points) propagate with one ``<f>_rows_into(X, u, w, T, p, out)`` call
    when the model has one (a row view passed to a call costs ~50 ns). The EKF uses a
    model's error-state ``<jac>_Fe_into`` and ``<Bw>_Qe_into`` (both must exist; each
    returns False when it does not apply).
    """
    if kind not in _LOOPS:
        raise ValueError(f"unknown filter kind {kind!r}")
    imp = _Imports()
    branches = {**_motion_branches(kind, motions, imp), **_sensor_branches(kind, sensors, imp)}
    funcs = [_function(name, branches.get(name, [])) for name in _OTHERWISE]
    loop_text = (_FILTER_DIR / _LOOPS[kind]).read_text()
    tail = ["", "", "# " + "-" * 76,
            f"# Generated by fusecli.filters.codegen: {_LOOPS[kind]} verbatim above, the",
            "# dispatch of this model set below (replacing the stubs the loop imports from",
            f"# fusecli.filters.dispatch) — do not edit. deps: {_deps()}",
            "import numpy as np", "from numba import njit", "",
            "from fusecli.filters import process as _pr", *imp.lines, ""]
    if kind != "pf":
        tail.append(f"IS_EKF = {kind == 'ekf'}")
    tail_text = "\n".join(tail) + "\n".join(funcs) + "\n"
    clash = (_top_level_names(loop_text) & _top_level_names(tail_text)) - _SHARED
    if clash:
        raise RuntimeError(f"codegen: the generated dispatch would rebind {sorted(clash)} of "
                           f"{_LOOPS[kind]}; rename them there or in codegen")
    return loop_text + tail_text


_scope: str = "combination"


def set_scope(scope: str) -> None:
    """``combination`` (default): one module per model and sensor set; ``registry``: one
    module per filter type covering every registry model and sensor (compiled once, then
    any combination starts without compiling — used by the tests)."""
    global _scope
    if scope not in ("combination", "registry"):
        raise ValueError(f"unknown kernel scope {scope!r}")
    _scope = scope


def _key(fn: Callable[..., object]) -> tuple[str, str]:
    return _ref(fn)


def slots(motion: MotionSet, sensors: Sequence[SensorSet]
          ) -> tuple[list[MotionSet], list[SensorSet]]:
    """The motion and sensor kernel sets of the module to use (sorted, deduplicated)."""
    ms = {tuple(_key(f) for f in motion): motion}
    ss = {tuple(_key(f) for f in s): s for s in sensors}
    if _scope == "registry" or os.environ.get("FUSE_KERNEL_SCOPE") == "registry":
        from fusecli.models.registry import MODELS

        for spec in MODELS.values():
            try:
                inst = spec.default()
            except Exception:  # a model that needs params is simply skipped
                continue
            k = inst.kernels
            if spec.kind == "motion":
                ms.setdefault(tuple(_key(f) for f in (k.f, k.jac, k.A, k.Bw)),
                              (k.f, k.jac, k.A, k.Bw))
            else:
                ss.setdefault(tuple(_key(f) for f in (k.h, k.H)), (k.h, k.H))
    return [ms[k] for k in sorted(ms)], [ss[k] for k in sorted(ss)]


def load(text: str) -> ModuleType:
    """Write (once) and import the generated module of this text."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    name = f"fuse_kernels_{digest}"
    if name in _loaded:
        return _loaded[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != text:
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _loaded[name] = module
    return module
