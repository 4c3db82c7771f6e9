"""Generate, cache and import the compiled kernel module of one (model, sensors, filter) set.

numba caches a function on disk only when everything it calls is a module-level global (a
jitted function passed as an argument is recompiled in every process). So for each
combination a small Python module is written whose loop calls the motion model's ``f``,
``jac``, ``A``, ``Bw`` and each sensor's ``h``, ``H`` by name (imported from
``kernels.f.py_func.__module__`` etc.), with ``@njit(cache=True)`` everywhere. The file is
named by a hash of its text, which embeds a digest of the filter library and model sources
(numba's cache only watches the file of the function itself), and lives in
``$FUSE_CACHE_DIR`` or ``$XDG_CACHE_HOME/fuse/kernels`` or ``~/.cache/fuse/kernels``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType

from fusecli.filters import _templates

_FILTER_DIR = Path(__file__).resolve().parent
_LIB_FILES = ("_templates.py", "ekf.py", "ukf.py", "pf.py", "linalg.py", "manifold.py",
              "process.py", "loop.py", "codegen.py")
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

_FPROP = {
    "ekf": ("{f(x, xn)}", 16),
    "ukf": ("for i in range(ns):\n{ind}        {f(chi[i], chin[i])}", 20),
    "pf": ("_pf.randn_zig(rng, Zf)\n{ind}    for i in range(npart):\n"
           "{ind}        {f(X[i], xn)}\n"
           "{ind}        _pf.add_noise(xn, W2, Zf[i * n:(i + 1) * n], X[i])", 16),
}


def _into_name(fn: Callable[..., object], suffix: str) -> tuple[str, str] | None:
    """(module, name) of the in-place variant ``<name><suffix>`` of a kernel, if it exists."""
    mod, name = _ref(fn)
    target = getattr(sys.modules.get(mod) or importlib.import_module(mod), name + suffix, None)
    return (mod, name + suffix) if target is not None else None


def _calls(k: int, alias: str, fn: Callable[..., object], suffix: str,
           imports: list[str]) -> str:
    """Import the in-place variant of slot (alias, k) if it exists; "i" when it does."""
    into = _into_name(fn, suffix)
    if into is not None:
        imports.append(f"from {into[0]} import {into[1]} as {alias}i{k}")
    return "i" if into is not None else ""


def source(kind: str, motions: Sequence[MotionSet], sensors: Sequence[SensorSet]) -> str:
    """Text of the generated module for filter ``kind`` over a set of models and sensors.

    ``motions[k]`` = (f, jac, A, Bw) of motion slot k (runtime id ``mid``), ``sensors[k]`` =
    (h, H) of sensor slot k (the runner maps each binding to its slot). A kernel's in-place
    variant (``<f>_into``, ``<jac>_F_into``, ``<A>_into``, ``<Bw>_into``, ``<h>_into``,
    ``<H>_into`` in the same module) is called when it exists; otherwise the allocating
    kernel's result is copied into the preallocated array. The PF (all particles) and the UKF
    (all sigma points) propagate with one ``<f>_rows_into(X, u, w, T, p, out)`` call when the
    model has one (no per-row calls: a row view passed to a call costs ~50 ns). The EKF uses a
    model's error-state ``<jac>_Fe_into`` and ``<Bw>_Qe_into`` (both must exist; each returns
    False when it does not apply) for the default route with van_loan noise.
    """
    T = _templates
    imports = ["from fusecli.models.sampling import zoh_nb as _zoh"]
    mcalls = []
    for k, kern in enumerate(motions):
        for alias, fn in zip(("_f", "_jac", "_A", "_Bw"), kern, strict=True):
            mod, name = _ref(fn)
            imports.append(f"from {mod} import {name} as {alias}{k}")
        f, jac, A, Bw = kern
        fi = _calls(k, "_f", f, "_into", imports)
        ji = _calls(k, "_jac", jac, "_F_into", imports)
        ai = _calls(k, "_A", A, "_into", imports)
        bi = _calls(k, "_Bw", Bw, "_into", imports)
        ri = _calls(k, "_fr", f, "_rows_into", imports) if kind in ("pf", "ukf") else ""
        ei = ""
        if kind == "ekf":  # the model's own error-state F_e and Q_e (models with a quaternion)
            fe = _into_name(jac, "_Fe_into")
            qe = _into_name(Bw, "_Qe_into")
            if fe is not None and qe is not None:
                imports.append(f"from {fe[0]} import {fe[1]} as _jacei{k}")
                imports.append(f"from {qe[0]} import {qe[1]} as _Qei{k}")
                ei = "i"
        mcalls.append((fi, ji, ai, bi, ri, ei))
    scalls = []
    for k, (h, H) in enumerate(sensors):
        for alias, fn in ((f"_h{k}", h), (f"_H{k}", H)):
            mod, name = _ref(fn)
            imports.append(f"from {mod} import {name} as {alias}")
        scalls.append((_calls(k, "_h", h, "_into", imports),
                       _calls(k, "_H", H, "_into", imports)))
    body, width = _FPROP[kind]
    ind = " " * width
    xs = "xm" if kind == "pf" else "x"
    step_ind = " " * (20 if kind == "ukf" else 16)

    def fcall(k: int, xin: str, xout: str) -> str:
        if mcalls[k][0]:
            return f"_fi{k}({xin}, u, w0, h, mp, {xout})"
        return f"_la.copy1({xout}, _f{k}({xin}, u, w0, h, mp))"

    def fprop_body(k: int) -> str:
        if mcalls[k][4] and kind == "ukf":  # all sigma points in one call
            return f"_fri{k}(chi, u, w0, h, mp, chin)"
        if mcalls[k][4]:  # all particles in one call (<f>_rows_into), then the noise
            return (f"_pf.randn_zig(rng, Zf)\n{ind}    _fri{k}(X, u, w0, h, mp, Xb)\n"
                    f"{ind}    _pf.add_noise_rows(Xb, W2, Zf, X)")
        text = body.replace("{ind}", ind)
        for xin, xout in (("x", "xn"), ("chi[i]", "chin[i]"), ("X[i]", "xn")):
            text = text.replace("{f(" + xin + ", " + xout + ")}", fcall(k, xin, xout))
        return text

    fprop = "\n".join(T.F_BRANCH.format(ind=ind, kw="elif" if k else "if", k=k,
                                         body=fprop_body(k))
                       for k in range(len(motions)))
    fprop += f"\n{ind}else:\n{ind}    pass"
    steps = []
    for k in range(len(motions)):
        _, ji, ai, bi, _, _ = mcalls[k]
        acall = (f"_Ai{k}({xs}, u, mp, Am)" if ai else f"_la.copy2(Am, _A{k}({xs}, u, mp))")
        bcall = (f"_Bwi{k}({xs}, u, mp, Bwm)" if bi
                 else f"_la.copy2(Bwm, _Bw{k}({xs}, u, mp))")
        fc = (f"_jaci{k}({xs}, u, h, mp, Fm)" if ji
              else f"_la.copy2(Fm, _jac{k}({xs}, u, h, mp)[0])")
        steps.append(T.MOTION_BRANCH.format(ind=step_ind, kw="elif" if k else "if", k=k,
                                            Acall=acall, Bwcall=bcall, Fcall=fc))
    step = "\n".join(steps) + "\n" + T.MOTION_ELSE.format(ind=step_ind)
    args = "sidx[s, :li], sp[s, :lp]"
    branches = []
    for k in range(len(sensors)):
        hi, Hi = scalls[k]
        if kind == "ekf":
            hc = (f"_hi{k}(x, {args}, yh)" if hi else f"_la.copy1(yh, _h{k}(x, {args}))")
            Hc = (f"_Hi{k}(x, {args}, Hm)" if Hi else f"_la.copy2(Hm, _H{k}(x, {args}))")
            branches.append(T.EKF_BRANCH.format(kw="elif" if k else "if", k=k, hcall=hc,
                                                Hcall=Hc))
        else:
            xi, yo = ("chi[i]", "Y[i]") if kind == "ukf" else ("X[i]", "Yh[i]")
            hc = (f"_hi{k}({xi}, {args}, {yo})" if hi
                  else f"_la.copy1({yo}, _h{k}({xi}, {args}))")
            tpl = T.SIGMA_BRANCH if kind == "ukf" else T.PF_BRANCH
            branches.append(tpl.format(kw="elif" if k else "if", k=k, hcall=hc))
    if kind == "ekf":
        branches.append(T.EKF_ELSE if branches else T.EKF_ELSE.replace("else:", "if True:"))
    dispatch = "\n".join(branches) if branches else "                pass"
    text = T.HEADER.format(deps=_deps(), imports="\n".join(imports))
    if kind == "pf":
        text += T.PF.format(step=step, noise=T.NOISE, dispatch=dispatch, fprop=fprop)
    else:
        fast = [T.FAST_BRANCH.format(k=k) for k in range(len(motions)) if mcalls[k][5]]
        if kind == "ekf" and fast:
            step4 = "\n".join("    " + line if line else line for line in step.split("\n"))
            pred = T.EKF_PREDICT_FAST.format(step=step4, noise=T.NOISE, fprop=fprop,
                                             fast="\n".join(fast))
        else:
            pred = (T.EKF_PREDICT if kind == "ekf" else T.UKF_PREDICT).format(
                step=step, noise=T.NOISE, fprop=fprop)
        upd = (T.EKF_UPDATE if kind == "ekf" else T.UKF_UPDATE).format(dispatch=dispatch)
        upd = "\n".join("    " + line if line else line for line in upd.split("\n"))
        text += (T.KF.replace("{predict}", pred).replace("{update}", upd)
                 .replace("{is_ekf}", "True" if kind == "ekf" else "False"))
    return text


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
