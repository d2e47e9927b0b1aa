"""The stutter-jump command (paper Sec. IV): a step of height A convolved with impulses.

Each move of stroke Delta is bang-bang when the stroke can be covered without
reaching the velocity limit V (t_acc = sqrt(Delta / A), peak A t_acc <= V) and
bang-coast-bang otherwise. The first move goes down (x_a: 0 -> -Delta_1), the
actuator pauses, then the second move goes up by Delta_2. For the reference
preset this gives amplitudes [-1, 2, -1, 1, -2, 1] at
[0, t1, 2 t1, 2 t1 + dt, 3 t1 + dt, 4 t1 + dt].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pogo_cli.physics.params import ModelParams

# Impulses closer than this (s) are one impulse: keeps a zero pause or a zero
# coast from leaving zero-length segments behind.
_MERGE_TOLERANCE_S = 1e-12


@dataclass(frozen=True)
class CommandParams:
    """Command shape: strokes in m (both >= 0), pause between the moves in s."""

    stroke_down: float
    stroke_up: float
    pause: float


def _move_impulses(stroke: float, direction: float, accel_max: float, vel_max: float):
    """Impulse times (s, from the move's start) and amplitudes (units of A) of one move."""
    if stroke == 0.0:
        return [], [], 0.0
    t_acc = math.sqrt(stroke / accel_max)
    if accel_max * t_acc <= vel_max:
        return [0.0, t_acc, 2.0 * t_acc], [direction, -2.0 * direction, direction], 2.0 * t_acc
    t_acc = vel_max / accel_max
    t_coast = stroke / vel_max - t_acc
    times = [0.0, t_acc, t_acc + t_coast, 2.0 * t_acc + t_coast]
    return times, [direction, -direction, -direction, direction], 2.0 * t_acc + t_coast


@dataclass(frozen=True)
class JumpCommand:
    """The actuator's prescribed motion.

    ``impulse_times`` (s) and ``impulse_amplitudes`` (units of ``accel_max``)
    define the acceleration ``accel_max * sum(amplitude_i for t_i < t)``: it
    switches just after each impulse time and is 0 at t = 0 exactly.
    ``segment_starts`` (s) and ``segment_accels`` (m/s^2) are the same thing as a
    piecewise-constant acceleration; the last segment runs to infinity at 0.
    """

    impulse_times: np.ndarray
    impulse_amplitudes: np.ndarray
    accel_max: float
    segment_starts: np.ndarray = field(repr=False)
    segment_accels: np.ndarray = field(repr=False)
    segment_velocities: np.ndarray = field(repr=False)
    segment_positions: np.ndarray = field(repr=False)

    @classmethod
    def build(cls, params: ModelParams, command: CommandParams) -> "JumpCommand":
        """Derive the impulse sequence from the actuator limits, the strokes and the pause."""
        a_max, v_max = params.actuator_max_accel, params.actuator_max_velocity
        down_t, down_a, down_len = _move_impulses(command.stroke_down, -1.0, a_max, v_max)
        up_t, up_a, _ = _move_impulses(command.stroke_up, 1.0, a_max, v_max)
        up_start = down_len + command.pause
        times = down_t + [up_start + t for t in up_t]
        amps = down_a + up_a
        merged_t: list[float] = []
        merged_a: list[float] = []
        for t, a in zip(times, amps):
            if merged_t and abs(t - merged_t[-1]) <= _MERGE_TOLERANCE_S:
                merged_a[-1] += a
            else:
                merged_t.append(t)
                merged_a.append(a)
        keep = [i for i, a in enumerate(merged_a) if a != 0.0]
        impulse_times = np.array([merged_t[i] for i in keep], dtype=float)
        impulse_amps = np.array([merged_a[i] for i in keep], dtype=float)
        return cls._from_impulses(impulse_times, impulse_amps, a_max)

    @classmethod
    def _from_impulses(cls, times: np.ndarray, amps: np.ndarray, accel_max: float) -> "JumpCommand":
        starts = np.unique(np.concatenate([[0.0], times]))
        levels = np.array([amps[times <= s].sum() for s in starts])
        # Round-off in the sum must not leave a tiny residual acceleration after
        # the last move: the actuator has to end at rest.
        levels[np.abs(levels) < 1e-9] = 0.0
        accels = accel_max * levels
        vel = np.zeros_like(starts)
        pos = np.zeros_like(starts)
        for i in range(1, starts.size):
            dt = starts[i] - starts[i - 1]
            vel[i] = vel[i - 1] + accels[i - 1] * dt
            pos[i] = pos[i - 1] + vel[i - 1] * dt + 0.5 * accels[i - 1] * dt * dt
        return cls(times, amps, accel_max, starts, accels, vel, pos)

    @property
    def end_time(self) -> float:
        """Time (s) of the last impulse: after it the actuator is at rest."""
        return float(self.impulse_times[-1]) if self.impulse_times.size else 0.0

    def _segment_index(self, t: np.ndarray) -> np.ndarray:
        # side="left" puts t == t_i into the segment before the switch, so the
        # acceleration changes just after each impulse time.
        return np.maximum(np.searchsorted(self.segment_starts, t, side="left") - 1, 0)

    def acceleration(self, t) -> np.ndarray:
        """Actuator acceleration xddot_a(t) in m/s^2 (t in s)."""
        t = np.asarray(t, dtype=float)
        idx = self._segment_index(t)
        return np.where(t <= 0.0, 0.0, self.segment_accels[idx])

    def velocity(self, t) -> np.ndarray:
        """Actuator velocity xdot_a(t) in m/s (t in s)."""
        t = np.asarray(t, dtype=float)
        idx = self._segment_index(t)
        tau = np.maximum(t - self.segment_starts[idx], 0.0)
        return self.segment_velocities[idx] + self.segment_accels[idx] * tau

    def position(self, t) -> np.ndarray:
        """Actuator position x_a(t) in m along the rod (t in s; 0 at the start)."""
        t = np.asarray(t, dtype=float)
        idx = self._segment_index(t)
        tau = np.maximum(t - self.segment_starts[idx], 0.0)
        return (
            self.segment_positions[idx]
            + self.segment_velocities[idx] * tau
            + 0.5 * self.segment_accels[idx] * tau * tau
        )

    def step_response_components(self, t) -> np.ndarray:
        """Each impulse's step, A * amplitude_i * H(t - t_i), as rows (m/s^2); they sum to the command."""
        t = np.asarray(t, dtype=float)
        return self.accel_max * self.impulse_amplitudes[:, None] * (t[None, :] > self.impulse_times[:, None])
