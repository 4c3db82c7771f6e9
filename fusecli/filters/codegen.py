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


def source(kind: str, motion_kernels: Sequence[Callable[..., object]],
           sensors: Sequence[tuple[Callable[..., object], Callable[..., object], int, int, int]
                             | None],
           nw: int, mmax: int, route: int, qmeth: int) -> str:
    """Text of the generated module.

    ``motion_kernels`` = (f, jac, A, Bw); ``sensors[s]`` = (h, H, len(idx), len(p), m) for a
    measurement binding s (or the virtual norm sensor), None for an input binding; ``route``
    1 = discretised linearisation; ``qmeth`` as ``process.METHODS``.
    """
    T = _templates
    imports = []
    for alias, fn in zip(("_f", "_jac", "_A", "_Bw"), motion_kernels, strict=True):
        mod, name = _ref(fn)
        imports.append(f"from {mod} import {name} as {alias}")
    if route == 1:
        imports.append("from fusecli.models.sampling import zoh_nb as _zoh")
    xs = "xm" if kind == "pf" else "x"
    step = (T.STEP_DISC if route == 1 else T.STEP_LIN).format(x=xs)
    noise = (T.NOISE_VL if qmeth == 2 else T.NOISE_OTHER).format(x=xs, qmeth=qmeth)
    branches = []
    for s, sen in enumerate(sensors):
        if sen is None:
            continue
        h, H = sen[0], sen[1]
        for alias, fn in ((f"_h{s}", h), (f"_H{s}", H)):
            mod, name = _ref(fn)
            imports.append(f"from {mod} import {name} as {alias}")
        tpl = {"ekf": T.EKF_BRANCH, "ukf": T.SIGMA_BRANCH, "pf": T.PF_BRANCH}[kind]
        branches.append(tpl.format(kw="elif" if branches else "if", s=s))
    if kind == "ekf":
        branches.append(T.EKF_ELSE if branches else T.EKF_ELSE.replace("else:", "if True:"))
    dispatch = "\n".join(branches) if branches else "                pass"
    text = T.HEADER.format(deps=_deps(), imports="\n".join(imports))
    if kind == "pf":
        text += T.PF.format(step=step, noise=noise, dispatch=dispatch)
    else:
        pred = (T.EKF_PREDICT if kind == "ekf" else T.UKF_PREDICT).format(step=step,
                                                                           noise=noise)
        upd = (T.EKF_UPDATE if kind == "ekf" else T.UKF_UPDATE).format(dispatch=dispatch)
        text += T.KF.replace("{predict}", pred).replace("{update}", upd)
    return text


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
