"""The named records the compiled event loops take (``kf_loop.run``, ``pf_loop.run``).

Plain ``NamedTuple`` classes: numba passes them to a jitted function as typed tuples whose
fields are read by name at no cost, and caches the function on disk (the classes are
importable by reference). A record handed whole to an inner jitted call is copied by value
(~0.45 µs per call measured for 25 arrays), so the loops take the fields out once per call
and pass arrays to the library. The runner (``fusecli.filters.runner``) fills them; the loops read
them and write into the arrays they hold (state, outputs, tape) in place. Scalars must keep
one type per field (``int``, ``float``, ``bool`` as annotated) or numba compiles a second
specialisation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

Array = np.ndarray


class Events(NamedTuple):
    """The merged, time-ordered event stream of one run (one row per event)."""

    t: Array  #: (N,) int64 stamp [ns]
    stream: Array  #: (N,) int64 binding index; −1 for an output-only row (output grid)
    y: Array  #: (N, k) float64 the sample's values (input or measurement), zero-padded
    out: Array  #: (N,) int64 output row written after the event; −1 for none


class Motion(NamedTuple):
    """The motion model of the run: its slot in the generated module and its parameters."""

    slot: int  #: which motion branch of the generated dispatch functions (``slot == k``)
    p: Array  #: (·,) float64 the model's parameter vector (``MotionModel.p``)
    noise_psd: Array  #: (n_w,) float64 process-noise PSDs (``MotionModel.noise_psd``); n_w
    noise_method: int  #: ``process.TQ``, ``TGQGT`` or ``VAN_LOAN``
    route: int  #: ``process.ROUTE_JACOBIAN`` (the model's jac) or ``ROUTE_ZOH`` (F = e^{A T})


class Bindings(NamedTuple):
    """The bound streams (the runner's bindings, then a virtual sensor if any), one row each."""

    slot: Array  #: (B,) int64 sensor slot of the generated dispatch; −1 for an input
    role: Array  #: (B,) int64 1 input, 0 measurement
    input_map: Array  #: (B, k) int64 input index of each value column; −1 unused
    m: Array  #: (B,) int64 measurement length
    n_idx: Array  #: (B,) int64 used length of the ``idx`` row
    n_par: Array  #: (B,) int64 used length of the ``par`` row
    idx: Array  #: (B, ·) int64 the sensor's state indices (``SensorModel.idx``)
    par: Array  #: (B, ·) float64 the sensor's parameter vector (``SensorModel.p``)
    R: Array  #: (B, m_max, m_max) float64 measurement covariance (m_max: the longest)
    nis_threshold: Array  #: (B,) float64 χ² threshold of the NIS gate; 0 ungated
    gate_timeout_ns: Array  #: (B,) int64 rejection run after which one update is forced; 0 never


class Settings(NamedTuple):
    """The run's scalar settings (filter options and array sizes)."""

    quat: int  #: first index of the multiplicatively estimated quaternion; −1 none
    quat_normalize: int  #: first index of a quaternion normalised after each step; −1 none
    virtual_sensor: int  #: binding row of the quaternion-norm virtual measurement; −1 none
    full_cov: bool  #: output rows keep the full covariance (else its diagonal)
    smooth: bool  #: write the smoother's tape
    max_dt: float  #: a longer step is a gap [s]
    sub_dt: float  #: sub-step of a gap [s]
    ess_threshold: float  #: PF: resample below this fraction of the particles
    resampling: int  #: PF: ``pf.RESAMPLING`` code
    ukf_alpha: float
    ukf_beta: float
    ukf_kappa: float


class KfState(NamedTuple):
    """The Kalman filters' state, updated in place (so a chunked run resumes exactly)."""

    x: Array  #: (n,) state
    P: Array  #: (n_e, n_e) error-state covariance
    u: Array  #: (n_u,) held input
    t_last: Array  #: (1,) int64 stamp [ns] of x
    rejecting: Array  #: (B,) int64 start [ns] of each binding's rejection run; loop.NO_RUN


class PfState(NamedTuple):
    """The particle filter's state, updated in place."""

    X: Array  #: (N_p, n) particles
    logw: Array  #: (N_p,) log-weights up to an additive constant
    u: Array  #: (n_u,) held input
    t_last: Array  #: (1,) int64
    rejecting: Array  #: (B,) int64
    rng: Array  #: (1,) uint64 xorshift state


class Outputs(NamedTuple):
    """What the loops write: output rows and per-event NIS / flags (and PF ESS)."""

    x: Array  #: (N_out, n)
    P: Array  #: (N_out, n_e, n_e) or (N_out, n_e, 1) for the diagonal
    nis: Array  #: (N,) NaN where no update
    flags: Array  #: (N,) int64 ``loop`` flag bits
    truth: Array  #: (N_out, n) truth rows (NaN row: none) or (0, n)
    nees: Array  #: (N_out,)
    ess: Array  #: (N,) PF effective sample size after a reweighting; (0,) for the KFs


class Tape(NamedTuple):
    """The smoother's tape from the chunk's first event on (row 0 = event e0)."""

    xf: Array  #: filtered x
    Pf: Array  #: filtered P
    xp: Array  #: predicted x⁻
    Pp: Array  #: predicted P⁻
    Phi: Array  #: error-state transition of the step into the event
