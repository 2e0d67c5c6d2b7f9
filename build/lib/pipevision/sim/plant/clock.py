"""Fixed-step integrators and a multi-rate clock for the simulated plant.

The plant advances at one base step `dt`; slower loops (vehicle DCL, navigation, sensors) are
tasks that fire every `k` base steps, as the multi-rate scheme of paper section III-B9 needs
(TPIK 1 at the vehicle DCL rate, TPIK 2 at the arm rate). Time is kept as an integer step count,
so `t = k * dt` never accumulates rounding.

The integrators work on plain Python lists of floats: for the 13 states of a vehicle, list
arithmetic is several times faster than numpy, whose cost on small arrays is call overhead.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pipevision.errors import ConfigError

Derivative = Callable[[list[float]], list[float]]


def euler_step(f: Derivative, x: list[float], dt: float) -> list[float]:
    """One explicit Euler step of x' = f(x) (first order; cheapest, least accurate)."""
    k1 = f(x)
    return [a + dt * b for a, b in zip(x, k1, strict=True)]


def heun_step(f: Derivative, x: list[float], dt: float) -> list[float]:
    """One Heun (explicit trapezoid, second order) step of x' = f(x)."""
    k1 = f(x)
    k2 = f([a + dt * b for a, b in zip(x, k1, strict=True)])
    h2 = 0.5 * dt
    return [a + h2 * (b + c) for a, b, c in zip(x, k1, k2, strict=True)]


def rk4_step(f: Derivative, x: list[float], dt: float) -> list[float]:
    """One classical fourth-order Runge-Kutta step of x' = f(x)."""
    h2 = 0.5 * dt
    k1 = f(x)
    k2 = f([a + h2 * b for a, b in zip(x, k1, strict=True)])
    k3 = f([a + h2 * b for a, b in zip(x, k2, strict=True)])
    k4 = f([a + dt * b for a, b in zip(x, k3, strict=True)])
    h6 = dt / 6.0
    return [
        a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)
    ]


INTEGRATORS: dict[str, Callable[[Derivative, list[float], float], list[float]]] = {
    "euler": euler_step,
    "heun": heun_step,
    "rk4": rk4_step,
}


def get_integrator(name: str) -> Callable[[Derivative, list[float], float], list[float]]:
    """Return the fixed-step integrator called `name` ('euler', 'heun' or 'rk4')."""
    try:
        return INTEGRATORS[name]
    except KeyError as err:
        raise ConfigError(
            f"unknown integrator {name!r}; expected one of {sorted(INTEGRATORS)}"
        ) from err


def period_steps(rate_hz: float, base_rate_hz: float, name: str = "task") -> int:
    """Number of base steps between firings of a loop running at `rate_hz`.

    Raises:
        ConfigError: if `rate_hz` is not positive, exceeds the base rate, or does not divide it.
    """
    if rate_hz <= 0.0 or base_rate_hz <= 0.0:
        raise ConfigError(f"{name}: rates must be > 0 Hz, got {rate_hz} Hz at base {base_rate_hz}")
    k = round(base_rate_hz / rate_hz)
    if k < 1 or abs(k * rate_hz - base_rate_hz) > 1e-6 * base_rate_hz:
        raise ConfigError(
            f"{name}: rate {rate_hz} Hz must divide the base rate {base_rate_hz} Hz "
            f"(base/rate = {base_rate_hz / rate_hz:.4g}); "
            f"choose e.g. {base_rate_hz / max(k, 1):g} Hz"
        )
    return k


@dataclass(frozen=True)
class Task:
    """A callback fired at base steps `k` with `k % every == offset`."""

    name: str  # unique name, for `MultiRateClock.due`
    every: int  # period in base steps (>= 1)
    offset: int  # phase in base steps, 0 <= offset < every
    fn: Callable[[], None]  # called with no arguments when due


class MultiRateClock:
    """Base-step counter plus tasks that fire every `k` base steps, in registration order.

    Usage: register tasks once, then call `tick()` at the start of every base step; it runs the
    tasks due at the current step and advances the step counter.
    """

    def __init__(self, base_dt: float) -> None:
        """Create a clock with base step `base_dt` [s] at step 0."""
        if not base_dt > 0.0:
            raise ConfigError(f"base_dt must be > 0 s, got {base_dt}")
        self.base_dt = float(base_dt)
        self.step_index = 0
        self._tasks: list[Task] = []

    @property
    def t(self) -> float:
        """Current time [s] (step_index * base_dt)."""
        return self.step_index * self.base_dt

    @property
    def tasks(self) -> tuple[Task, ...]:
        """Registered tasks, in firing order."""
        return tuple(self._tasks)

    def add_task(self, name: str, every: int, fn: Callable[[], None], offset: int = 0) -> None:
        """Register `fn` to fire every `every` base steps, at steps with `k % every == offset`."""
        if every < 1 or not 0 <= offset < every:
            raise ConfigError(
                f"task {name!r}: need every >= 1 and 0 <= offset < every, got "
                f"every={every}, offset={offset}"
            )
        if any(task.name == name for task in self._tasks):
            raise ConfigError(f"task {name!r} is already registered; task names must be unique")
        self._tasks.append(Task(name, int(every), int(offset), fn))

    def due(self, name: str) -> bool:
        """Whether task `name` fires at the current step."""
        for task in self._tasks:
            if task.name == name:
                return self.step_index % task.every == task.offset
        raise ConfigError(f"no task named {name!r}; registered: {[t.name for t in self._tasks]}")

    def tick(self) -> None:
        """Run the tasks due at the current step, then advance one base step."""
        k = self.step_index
        for task in self._tasks:
            if k % task.every == task.offset:
                task.fn()
        self.step_index = k + 1

    def reset(self) -> None:
        """Go back to step 0 (tasks stay registered)."""
        self.step_index = 0
