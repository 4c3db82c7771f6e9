"""The model interface the filters depend on: ``MotionModel`` and ``SensorModel``.

Motion model (continuous ``ẋ = a(x, u, w)``, discrete ``x⁺ = f(x, u, w, T)``)
-----------------------------------------------------------------------------

Attributes

* ``name`` — the registry (YAML) name; ``state_names``, ``state_units`` (tuples, state order);
  ``input_names`` (sensed inputs u, empty if none); ``noise_names`` (process noise w);
* ``params`` — a frozen dataclass (every model's has ``noise``, ``noise_discretization`` and
  ``route``); ``p`` — the float64 parameter vector handed to the compiled kernels;
* ``quaternion_slice`` — ``slice`` of a unit quaternion in the state (body-to-world,
  scalar first) or ``None``, so filters can do a multiplicative error-state update;
* ``kernels`` — a ``MotionKernels`` of **module-level** ``@numba.njit(cache=True)`` functions
  (float64 arrays and scalars only; ``u`` / ``w`` of length 0 when a model has none)::

      a(x, u, w, p) -> xdot             continuous dynamics
      f(x, u, w, T, p) -> x_next        discretisation of the model's route
      jac(x, u, T, p) -> (F, G)         ∂f/∂x, ∂f/∂w at w = 0 (linearised discretisation)
      A(x, u, p) -> (n, n)              ∂a/∂x at w = 0
      Bw(x, u, p) -> (n, n_w)           ∂a/∂w

  A compiled filter loop should call them as globals (``kernels.f.py_func.__module__`` and
  ``__name__`` give their import path); the discretised-linearisation Jacobian is
  ``fusecli.models.sampling.zoh_nb(A(x,u,p), Bw(x,u,p), T)``.

  Optional allocation-free variants in the same module, found by name by the generated filter
  loops (``fusecli.filters.codegen``): ``<f>_into``, ``<jac>_F_into``, ``<A>_into``,
  ``<Bw>_into``, ``<f>_rows_into`` (every row of a matrix of states: particles, sigma
  points) and, for a model with a quaternion, its error-state transition and process noise
  ``<jac>_Fe_into(x, u, T, p, Fe) -> bool`` and ``<Bw>_Qe_into(x, u, T, p, qw, Qe) -> bool``
  (right perturbation ``q = q̂ ⊗ Exp(δθ)``; the exact discretisation of the linearised error
  dynamics, used by the EKF with the default route and van_loan noise; False: not
  applicable, the generic path runs). ``rigid_body`` has all of them.

Methods (x, u, w are (n,), (n_u,), (n_w,) float arrays; ``u``/``w`` may be ``None`` = 0)

* ``a(x, u, w)``, ``f(x, u, w, T)``, ``A(x, u)``, ``Bw(x, u)``;
* ``jacobians(x, u, T) -> (F, G)`` with ``F = ∂f/∂x``, ``G = ∂f/∂w`` at w = 0, by
  ``params.route``: ``"linearized_discretization"`` (default: the analytic derivative of the
  model's discrete f, exact where f is) or ``"discretized_linearization"``
  (``F = e^{AT}``, ``G = ∫₀ᵀe^{Aτ}dτ B_w`` with A, B_w at (x, u));
* ``Q(T, x=None, u=None) -> (n, n)`` the discrete process-noise covariance by
  ``params.noise_discretization`` ∈ {"TQ", "TGQGT", "van_loan"} (see ``sampling``), from the
  PSD ``params.noise`` of w (units ``[w]²·s``); nonlinear models need x (and u);
* ``normalize(x)`` — e.g. the quaternion projection; identity by default.

How w enters f: w is the continuous noise held constant over the step. Linear models (and
models where w adds to a sensed input) are exact in w; otherwise f is exact at w = 0 and w
enters to first order, ``f = φ_T(x, u) + G w`` with G the exact ∂φ/∂w (each docstring says
which). A discrete noise sample consistent with PSD Q is ``Cov w_k = Q/T``; filters should
add ``Q(T, x, u)`` instead.

Sensor model ``y = h(x, u) + e``, ``e ~ N(0, R)``
--------------------------------------------------

``name``, ``meas_names``, ``meas_units``, ``params``, ``R`` (m×m), ``required_states`` and
``optional_states`` (state names it reads; optional ones count as 0 when the motion model
lacks them), ``state_names`` (the layout it is bound to), ``idx`` (int64 index array into
that layout, −1 for an absent optional state), ``bind(state_names) -> SensorModel`` (a copy
bound to a motion model's layout), ``indices(state_names)``, ``h(x, u=None)``,
``H(x, u=None) -> (m, n)``, and ``kernels = SensorKernels(h, H)`` compiled as
``h(x, idx, p)`` / ``H(x, idx, p)``.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, NamedTuple

import numpy as np

from fusecli.errors import ModelError
from fusecli.models import sampling

Array = np.ndarray

ROUTES = ("linearized_discretization", "discretized_linearization")


def _doc(text: str, choices: Sequence[str] | None = None, unit: str = "") -> dict[str, Any]:
    """Field metadata: description, allowed choices and unit (read by the registry)."""
    return {"doc": text, "choices": tuple(choices) if choices else None, "unit": unit}


def param(default: Any, text: str, choices: Sequence[str] | None = None, unit: str = "") -> Any:
    """A documented dataclass field (tuples for sequence defaults)."""
    if isinstance(default, list):
        default = tuple(default)
    return dataclasses.field(default=default, metadata=_doc(text, choices, unit))


@dataclasses.dataclass(frozen=True)
class MotionParams:
    """Parameters common to every motion model."""

    noise: float | tuple[float, ...] = param(
        1.0, "process-noise PSD of w, one value or one per noise component", unit="[w]²·s"
    )
    noise_discretization: str = param(
        "van_loan", "discrete process noise: TQ (12.14d), TGQGT (12.14e) or exact van_loan",
        ("TQ", "TGQGT", "van_loan"),
    )
    route: str = param(
        "linearized_discretization", "how jacobians() linearises", ROUTES
    )


@dataclasses.dataclass(frozen=True)
class SensorParams:
    """Parameters common to every sensor model."""

    std: float | tuple[float, ...] = param(
        1.0, "measurement-noise standard deviation, one value or one per component"
    )


class MotionKernels(NamedTuple):
    """The compiled per-step functions of a motion model (module-level njit functions)."""

    a: Callable[..., Array]
    f: Callable[..., Array]
    jac: Callable[..., tuple[Array, Array]]
    A: Callable[..., Array]
    Bw: Callable[..., Array]


class SensorKernels(NamedTuple):
    """The compiled functions of a sensor model: ``h(x, idx, p)``, ``H(x, idx, p)``."""

    h: Callable[..., Array]
    H: Callable[..., Array]


def _vec(v: Any, n: int, what: str) -> Array:
    """Return v as a float64 (n,) array (None → zeros)."""
    if v is None:
        return np.zeros(n)
    arr = np.asarray(v, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {np.shape(v)}")
    return np.ascontiguousarray(arr)


def check_choice(params: Any, name: str, where: str | None = None) -> None:
    """Raise ModelError if ``params.<name>`` is not one of its field's choices."""
    for fld in dataclasses.fields(params):
        if fld.name == name and fld.metadata.get("choices"):
            value = getattr(params, name)
            if str(value) not in map(str, fld.metadata["choices"]):
                raise ModelError(
                    f"invalid value {value!r} for parameter '{name}'",
                    where=where,
                    hint=f"valid choices: {', '.join(map(str, fld.metadata['choices']))}",
                )


def validate_choices(params: Any, where: str | None = None) -> None:
    """Check every field with choices."""
    for fld in dataclasses.fields(params):
        if fld.metadata.get("choices"):
            check_choice(params, fld.name, where)


class MotionModel:
    """Base of all motion models; subclasses set the attributes and ``kernels``."""

    name: ClassVar[str] = ""
    Params: ClassVar[type] = MotionParams
    state_names: tuple[str, ...] = ()
    state_units: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    noise_names: tuple[str, ...] = ()
    quaternion_slice: slice | None = None
    kernels: MotionKernels
    equations: ClassVar[str] = ""
    linear: ClassVar[bool] = False

    def __init__(self, params: Any = None, *, where: str | None = None) -> None:
        self.params = self.Params() if params is None else params
        self.where = where
        validate_choices(self.params, where)
        self._setup()
        self.p = np.ascontiguousarray(self._param_vector(), dtype=np.float64)
        self.noise_psd = self._noise_psd()

    # ----------------------------------------------------------------- subclass hooks
    def _setup(self) -> None:
        """Set layout attributes from params (override)."""

    def _param_vector(self) -> Array:
        """Float64 parameter vector for the kernels (override)."""
        return np.zeros(1)

    def _check(self, x: Array) -> None:
        """Hook for state checks before evaluation (e.g. gimbal lock)."""

    # ----------------------------------------------------------------- helpers
    @property
    def n(self) -> int:
        """State dimension."""
        return len(self.state_names)

    def _noise_psd(self) -> Array:
        nw = len(self.noise_names)
        q = np.asarray(self.params.noise, dtype=np.float64).reshape(-1)
        if q.size == 1:
            q = np.full(nw, float(q[0]))
        if q.shape != (nw,) or np.any(q < 0) or not np.all(np.isfinite(q)):
            raise ModelError(
                f"parameter 'noise' of model '{self.name}' needs one non-negative value or "
                f"{nw} ({', '.join(self.noise_names)}), got {self.params.noise!r}",
                where=self.where,
            )
        return q

    def _xuw(self, x: Any, u: Any, w: Any = None) -> tuple[Array, Array, Array]:
        xx = _vec(x, self.n, "x")
        uu = _vec(u, len(self.input_names), "u")
        ww = _vec(w, len(self.noise_names), "w")
        self._check(xx)
        return xx, uu, ww

    # ----------------------------------------------------------------- interface
    def a(self, x: Array, u: Array | None = None, w: Array | None = None) -> Array:
        """Continuous dynamics ẋ = a(x, u, w)."""
        xx, uu, ww = self._xuw(x, u, w)
        return self.kernels.a(xx, uu, ww, self.p)

    def f(self, x: Array, u: Array | None = None, w: Array | None = None, T: float = 1.0) -> Array:
        """Discrete dynamics x(t+T) = f(x, u, w, T)."""
        xx, uu, ww = self._xuw(x, u, w)
        return self.kernels.f(xx, uu, ww, float(T), self.p)

    def A(self, x: Array | None = None, u: Array | None = None) -> Array:
        """Continuous Jacobian ∂a/∂x at w = 0."""
        xx, uu, _ = self._xuw(self.default_state() if x is None else x, u)
        return self.kernels.A(xx, uu, self.p)

    def Bw(self, x: Array | None = None, u: Array | None = None) -> Array:
        """Continuous noise gain ∂a/∂w."""
        xx, uu, _ = self._xuw(self.default_state() if x is None else x, u)
        return self.kernels.Bw(xx, uu, self.p)

    def jacobians(
        self, x: Array, u: Array | None = None, T: float = 1.0
    ) -> tuple[Array, Array]:
        """``(F, G) = (∂f/∂x, ∂f/∂w)`` at w = 0 by the model's route."""
        xx, uu, _ = self._xuw(x, u)
        if self.params.route == "discretized_linearization":
            return sampling.zoh_nb(self.kernels.A(xx, uu, self.p), self.kernels.Bw(xx, uu, self.p),
                                   float(T))
        return self.kernels.jac(xx, uu, float(T), self.p)

    def Q(self, T: float, x: Array | None = None, u: Array | None = None) -> Array:
        """Discrete process-noise covariance (n, n) by ``params.noise_discretization``."""
        if x is None:
            if not self.linear:
                warnings.warn(
                    f"{self.name}: Q(T) without x uses the default state "
                    "(the model is nonlinear)",
                    stacklevel=2,
                )
            x = self.default_state()
        xx, uu, _ = self._xuw(x, u)
        A = self.kernels.A(xx, uu, self.p)
        Bw = self.kernels.Bw(xx, uu, self.p)
        Qw = np.diag(self.noise_psd)
        method = self.params.noise_discretization
        T = float(T)
        if method == "TQ":
            return sampling.noise_tq(Bw, Qw, T)
        if method == "TGQGT":
            F, _ = self.jacobians(xx, uu, T)
            return sampling.noise_tgqgt(F, Bw, Qw, T)
        return sampling.van_loan_nb(A, Bw @ Qw @ Bw.T, T)

    def normalize(self, x: Array) -> Array:
        """Project the state onto its manifold (identity by default)."""
        return np.asarray(x, dtype=np.float64)

    def default_state(self) -> Array:
        """A representative operating point (zeros; unit quaternion where there is one)."""
        x = np.zeros(self.n)
        if self.quaternion_slice is not None:
            x[self.quaternion_slice.start] = 1.0
        return x

    def describe(self) -> str:
        """Equations and state order, for ``fuse models NAME``."""
        lines = [f"{self.name}: {type(self).__doc__.strip().splitlines()[0]}", ""]
        lines.append("state  " + ", ".join(
            f"{i}:{s} [{u}]" for i, (s, u) in enumerate(zip(self.state_names, self.state_units,
                                                              strict=True))))
        lines.append("input  " + (", ".join(self.input_names) or "—"))
        lines.append("noise  " + ", ".join(self.noise_names))
        lines.append("")
        lines.append(self.equations.strip())
        return "\n".join(lines)


class SensorModel:
    """Base of all sensor models ``y = h(x, u) + e``; bind to a state layout by name."""

    name: ClassVar[str] = ""
    Params: ClassVar[type] = SensorParams
    meas_names: tuple[str, ...] = ()
    meas_units: tuple[str, ...] = ()
    required_states: tuple[str, ...] = ()
    optional_states: tuple[str, ...] = ()
    #: what an absent optional state counts as in h (scale factors: 1; biases: 0)
    absent_value: ClassVar[str] = "0"
    kernels: SensorKernels
    equations: ClassVar[str] = ""

    def __init__(self, params: Any = None, *, where: str | None = None) -> None:
        self.params = self.Params() if params is None else params
        self.where = where
        validate_choices(self.params, where)
        self._setup()
        self.p = np.ascontiguousarray(self._param_vector(), dtype=np.float64)
        std = np.asarray(self.params.std, dtype=np.float64).reshape(-1)
        m = len(self.meas_names)
        if std.size == 1:
            std = np.full(m, float(std[0]))
        if std.shape != (m,) or np.any(std < 0):
            raise ModelError(
                f"parameter 'std' of sensor '{self.name}' needs one value or {m}, "
                f"got {self.params.std!r}",
                where=where,
            )
        self.R = np.diag(std**2)
        self.state_names = self.required_states + self.optional_states
        self.idx = self.indices(self.state_names)

    def _setup(self) -> None:
        """Set layout attributes from params (override)."""

    def _param_vector(self) -> Array:
        return np.zeros(1)

    def _slots(self) -> tuple[str, ...]:
        """The state names in the order of the kernel's index array."""
        return self.required_states + self.optional_states

    def indices(self, state_names: Sequence[str]) -> Array:
        """Index array of this sensor's states in ``state_names`` (−1: absent optional)."""
        pos = {s: i for i, s in enumerate(state_names)}
        missing = [s for s in self.required_states if s not in pos]
        if missing:
            raise ModelError(
                f"sensor '{self.name}' needs state(s) {', '.join(missing)} which the motion "
                f"model does not have (states: {', '.join(state_names)})",
                where=self.where,
                hint="choose a motion model with these states",
            )
        return np.array([pos.get(s, -1) for s in self._slots()], dtype=np.int64)

    def bind(self, state_names: Sequence[str]) -> SensorModel:
        """Return a copy of this sensor bound to a motion model's state layout."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.idx = self.indices(state_names)
        new.state_names = tuple(state_names)
        return new

    def h(self, x: Array, u: Array | None = None) -> Array:
        """Predicted measurement h(x)."""
        return self.kernels.h(_vec(x, len(self.state_names), "x"), self.idx, self.p)

    def H(self, x: Array, u: Array | None = None) -> Array:
        """Jacobian ∂h/∂x (m, n) in the bound layout."""
        return self.kernels.H(_vec(x, len(self.state_names), "x"), self.idx, self.p)

    def describe(self) -> str:
        """Equations and state use, for ``fuse models NAME``."""
        lines = [f"{self.name}: {type(self).__doc__.strip().splitlines()[0]}", ""]
        lines.append("measures  " + ", ".join(
            f"{m} [{u}]" for m, u in zip(self.meas_names, self.meas_units, strict=True)))
        lines.append("needs     " + ", ".join(self.required_states))
        if self.optional_states:
            lines.append("optional  " + ", ".join(self.optional_states)
                         + f" ({self.absent_value} if absent)")
        lines.append("")
        lines.append(self.equations.strip())
        return "\n".join(lines)
