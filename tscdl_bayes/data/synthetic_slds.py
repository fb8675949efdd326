"""A seeded switched linear dynamical system with known regimes (paper Section III-A), for testing SLDS models.

Each demonstration follows x(t+1) = A_k x(t) + b_k + e(t), e(t) ~ N(0, sigma^2 I), with the regime k switching a
few times per demo along a known sequence. Regime k is either

* ``rotational`` (default): a slowly contracting rotation about its own centre c_k, in two planes (dims 0-1 and
  2-3, then 4-5, ...): A_k = rho R(theta_k1, theta_k2, ...), b_k = (I - A_k) c_k, so the state circles c_k; or
* a constant drift (``rotational=False``): A_k = I, b_k = v_k, like the paper's point robot moving in a straight line.

``noise`` sets sigma as a multiple of the RMS per-coordinate step change |x(t+1) - x(t)| of the noise-free system
(measured on a pilot run with the same seed). ``noise=1`` (``FLICKER_NOISE``) is the "flicker" condition: the
noise is as large as the signal's step-to-step change, the regime in which a mixture over short windows flickers
between components every few frames while the true regime is constant for tens of frames.

Frame convention (shared with :mod:`tscdl_bayes.changepoints.slds` and the paper's synthetic task): frame t >= 1 is
labelled with the regime of the step x(t-1) -> x(t) that produced it (frame 0 with the first step's regime), so the
true transition frames (the last frame before the regime changes, paper III-A) are the frames t whose label differs
from frame t+1's: x(t) is the last state the old regime produced and the first one the new regime acts on.
Randomness only through ``np.random.default_rng(seed)``, one independent stream per demo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tscdl_bayes.data.demo import Demonstration, DemoSet

__all__ = ["SyntheticSLDS", "make_slds", "FLICKER_NOISE"]

#: ``noise`` of the flicker condition: process noise as large as the RMS per-coordinate step change.
FLICKER_NOISE = 1.0


@dataclass
class SyntheticSLDS:
    """What :func:`make_slds` returns.

    Attributes
    ----------
    demos : DemoSet
        Kinematics ``x1..xd``, per-frame labels ``"0".."K-1"`` (the true regime of the frame, convention above).
    truth : dict[str, ndarray]
        0-based true transition frames per demo id.
    regimes : dict[str, ndarray]
        (T,) int true regime per frame (the labels as integers).
    step_regimes : dict[str, ndarray]
        (T-1,) int regime of the step x(t) -> x(t+1).
    A, b : (K, d, d), (K, d)
        The true dynamics.
    noise_sd : float
        sigma, the process-noise sd.
    settings : dict
        The arguments.
    """

    demos: DemoSet
    truth: dict[str, np.ndarray]
    regimes: dict[str, np.ndarray]
    step_regimes: dict[str, np.ndarray]
    A: np.ndarray
    b: np.ndarray
    noise_sd: float
    settings: dict = field(default_factory=dict)


def _rotation(thetas: np.ndarray, dim: int, rho: float) -> np.ndarray:
    A = np.eye(dim)
    for p, th in enumerate(thetas):
        i, j = 2 * p, 2 * p + 1
        if j >= dim:
            break
        c, s = np.cos(th), np.sin(th)
        A[i, i], A[i, j], A[j, i], A[j, j] = c, -s, s, c
    return rho * A


def _regimes(n_regimes: int, dim: int, rotational: bool, spread: float, rng: np.random.Generator):
    A = np.empty((n_regimes, dim, dim))
    b = np.empty((n_regimes, dim))
    centres = np.empty((n_regimes, dim))
    for k in range(n_regimes):
        # centres on a ring (plus a jitter), so every pair of regimes is well separated
        phase = 2 * np.pi * k / n_regimes
        c = np.zeros(dim)
        c[0::2] = spread * np.cos(phase + np.arange(len(c[0::2])) * 0.7)
        c[1::2] = spread * np.sin(phase + np.arange(len(c[1::2])) * 0.7)
        c += rng.normal(0.0, 0.1 * spread, size=dim)
        centres[k] = c
        if rotational:
            signs = rng.choice([-1.0, 1.0], size=(dim + 1) // 2)
            thetas = signs * rng.uniform(0.15, 0.35, size=(dim + 1) // 2)
            A[k] = _rotation(thetas, dim, rho=0.99)
            b[k] = (np.eye(dim) - A[k]) @ c
        else:
            A[k] = np.eye(dim)
            v = rng.normal(size=dim)
            b[k] = 0.3 * spread * v / np.linalg.norm(v)
    return A, b, centres


def _schedule(n_switches: int, n_regimes: int, segment_steps: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Regime of every step: n_switches + 1 segments, consecutive segments in different regimes."""
    lo, hi = segment_steps
    seq = [int(rng.integers(n_regimes))]
    for _ in range(n_switches):
        seq.append(int(rng.choice([k for k in range(n_regimes) if k != seq[-1]])))
    lengths = rng.integers(lo, hi + 1, size=len(seq))
    return np.repeat(np.array(seq), lengths)


def _simulate(A, b, steps, x0, sigma, rng) -> np.ndarray:
    x = np.empty((len(steps) + 1, len(x0)))
    x[0] = x0
    noise = rng.normal(0.0, 1.0, size=(len(steps), len(x0))) * sigma
    for t, k in enumerate(steps):
        x[t + 1] = A[k] @ x[t] + b[k] + noise[t]
    return x


def make_slds(
    n_demos: int = 6,
    *,
    n_regimes: int = 3,
    dim: int = 4,
    n_switches: int = 3,
    segment_steps: tuple[int, int] = (30, 50),
    rotational: bool = True,
    noise: float = 0.1,
    spread: float = 2.0,
    seed: int = 0,
) -> SyntheticSLDS:
    """Simulate ``n_demos`` demonstrations of a K-regime switched linear system in ``dim`` dimensions.

    Parameters
    ----------
    n_demos : number of demos (ids ``slds01``, ``slds02``, ...)
    n_regimes : K, the number of true regimes (the dynamics are shared by all demos)
    dim : state dimension d (>= 2)
    n_switches : regime switches per demo (so ``n_switches`` true transitions per demo)
    segment_steps : (min, max) steps per segment, drawn uniformly per segment
    rotational : rotations about per-regime centres (True) or constant drifts (False)
    noise : process-noise sd as a multiple of the noise-free RMS per-coordinate step change (FLICKER_NOISE = 1)
    spread : distance scale of the regime centres (and of the drift speed)
    seed : seed of ``np.random.default_rng``; same seed, same output
    """
    if dim < 2:
        raise ValueError(f"dim must be >= 2, got {dim}")
    if n_regimes < 2 or n_switches < 0 or n_demos < 1:
        raise ValueError("need n_regimes >= 2, n_switches >= 0, n_demos >= 1")
    root = np.random.default_rng(seed)
    sys_rng, *demo_rngs = root.spawn(n_demos + 1)
    A, b, centres = _regimes(n_regimes, dim, rotational, spread, sys_rng)
    plans = []
    for rng in demo_rngs:
        sched_rng, init_rng, noise_rng = rng.spawn(3)
        steps = _schedule(n_switches, n_regimes, segment_steps, sched_rng)
        x0 = centres[steps[0]] + init_rng.normal(0.0, 0.5 * spread, size=dim)
        plans.append((steps, x0, noise_rng))
    # the noise scale: RMS per-coordinate step change of the noise-free trajectories (same schedules and starts)
    pilot = [_simulate(A, b, steps, x0, 0.0, np.random.default_rng(0)) for steps, x0, _ in plans]
    step_rms = float(np.sqrt(np.mean(np.concatenate([np.diff(x, axis=0) ** 2 for x in pilot]))))
    sigma = float(noise) * step_rms
    width = max(2, len(str(n_demos)))
    demos, truth, regimes, step_regimes = [], {}, {}, {}
    for i, (steps, x0, noise_rng) in enumerate(plans):
        demo_id = f"slds{i + 1:0{width}d}"
        x = _simulate(A, b, steps, x0, sigma, noise_rng)
        frame_regime = np.concatenate([steps[:1], steps])  # frame t >= 1: the step that produced it
        demos.append(
            Demonstration(
                id=demo_id,
                kinematics=x,
                columns=tuple(f"x{j + 1}" for j in range(dim)),
                labels=frame_regime.astype(str),
                rate_hz=10.0,
                source=f"synthetic SLDS {demo_id}",
            )
        )
        truth[demo_id] = np.flatnonzero(frame_regime[:-1] != frame_regime[1:]).astype(int)
        regimes[demo_id] = frame_regime.astype(int)
        step_regimes[demo_id] = steps.astype(int)
    settings = {
        "n_demos": n_demos,
        "n_regimes": n_regimes,
        "dim": dim,
        "n_switches": n_switches,
        "segment_steps": list(segment_steps),
        "rotational": bool(rotational),
        "noise": float(noise),
        "spread": float(spread),
        "seed": seed,
        "step_rms": step_rms,
    }
    return SyntheticSLDS(DemoSet(demos, fmt="synthetic-slds"), truth, regimes, step_regimes, A, b, sigma, settings)
