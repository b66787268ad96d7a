"""Resampling marker tracks from the capture rate to the control rate.

CMU captures at 120 Hz; the humanoid acts every 0.015 s (66.67 Hz), so 120 / 66.67 = 1.8 capture
frames per step and no subsampling by an integer works. A shape-preserving cubic
(:class:`scipy.interpolate.PchipInterpolator`: no overshoot between samples, so a foot resting on
the floor does not dip below it) interpolates positions; velocities are its exact derivative, so
integrating them gives back the positions.

Before that, :func:`lowpass` removes capture jitter. CMU joint angles jitter by ~0.5° from frame
to frame; at a 0.4 m lever that is ±0.5 m/s of velocity noise at 120 Hz, comparable with a
walking knee's real speed, and the PCHIP derivative passes it straight into the velocity
features (a trapezoid over 0.015 s then misses the positions by up to 3 cm per step). A
zero-phase (forward-backward) Butterworth low-pass at 10 Hz — above the content of walking and
jogging (≈6 Hz, the usual gait-analysis cut-off) and keeping a kick's peak foot speed — leaves
per-step integration errors below a millimetre.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.signal import butter, sosfiltfilt

DEFAULT_CUTOFF_HZ = 10.0


def lowpass(
    positions: np.ndarray, fps: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ, order: int = 4
) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (no lag: forward then backward pass)."""
    positions = np.asarray(positions, dtype=np.float64)
    if not 0 < cutoff_hz < fps / 2:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {fps / 2}) for {fps} fps")
    sos = butter(order, cutoff_hz, fs=fps, output="sos")
    # Short clips (tests) cannot take scipy's default padding of 3 filter lengths.
    padlen = min(3 * (2 * len(sos) + 1), positions.shape[0] - 1)
    return sosfiltfilt(sos, positions, axis=0, padlen=padlen)


def target_times(num_frames: int, source_dt: float, target_dt: float) -> np.ndarray:
    """``0, target_dt, 2·target_dt, ...`` up to the last source sample (inclusive)."""
    if num_frames < 2:
        raise ValueError(f"need at least 2 frames to resample, got {num_frames}")
    if not (source_dt > 0 and target_dt > 0):
        raise ValueError(f"time steps must be positive, got {source_dt} and {target_dt}")
    duration = (num_frames - 1) * source_dt
    count = int(np.floor(duration / target_dt + 1e-9)) + 1
    return np.arange(count) * target_dt


def resample(
    positions: np.ndarray, source_dt: float, target_dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities on the ``target_dt`` grid from samples every ``source_dt``.

    Args:
        positions: ``(T, ...)`` samples at ``0, source_dt, ...`` (any trailing shape).
    Returns:
        ``(positions, velocities)``, each ``(T', ...)`` at :func:`target_times`; velocities are
        the interpolant's derivative (units per second).
    """
    positions = np.asarray(positions, dtype=np.float64)
    times = np.arange(positions.shape[0]) * source_dt
    grid = target_times(positions.shape[0], source_dt, target_dt)
    spline = PchipInterpolator(times, positions, axis=0)
    return spline(grid), spline.derivative()(grid)
