"""Pieces of a native run shared by the stance leg's paths (:mod:`sim.backends.native`) and the
other plant families' (:mod:`sim.backends.native_family`): a controller step whose failure is a
divergence, the divergence's error, the integrator counters, and the result (or the error with
the partial result attached)."""

from __future__ import annotations

from arc.base import Controller
from exodyn.errors import ExodynError, SimulationError
from sim.loop import make_result
from sim.loop.integrator import DEFAULT_TOLERANCES
from sim.results.result import SimulationResult

__all__ = ["ControllerRaised", "controller_step", "divergence", "finish_result", "native_stats"]


def finish_result(
    setup: object,
    logs: dict,
    status: str,
    message: str,
    error: SimulationError | None,
    wall: float,
    integrator: str,
    final_leg: object,
    stats: dict,
) -> SimulationResult:
    """The result of a run, or its error raised with the partial result attached
    (``error.result``; None when the first period failed and there is no sample)."""
    if not len(logs["t"]):
        if error is None:  # interrupted before the first sample
            raise KeyboardInterrupt
        error.result = None  # type: ignore[attr-defined]
        raise error
    result = make_result(setup, logs, "native", status, message, wall, integrator, final_leg, stats)
    if error is not None:
        error.result = result  # type: ignore[attr-defined]
        raise error
    return result


def native_stats(counters: dict, integrator: str) -> dict:
    """``meta["integrator_stats"]`` from the native counters (as sim.loop.run_python)."""
    if integrator == "rk45":
        stats = {k: int(counters[k]) for k in ("evaluations", "accepted", "rejected", "forced")}
        stats["tolerances"] = DEFAULT_TOLERANCES.as_dict()
        return stats
    return {"evaluations": int(counters["evaluations"])}


class ControllerRaised(Exception):
    """An exception a controller's ``step`` raised that is not one of exodyn's errors (a bug
    in a user controller, ...): the loop turns it into a divergence at time ``t``."""

    def __init__(self, name: str, t: float, cause: Exception) -> None:
        super().__init__(f"controller {name} raised {type(cause).__name__}: {cause}")
        self.t = t
        self.cause = cause


def controller_step(ctrl: Controller, m: object, name: str, t: float) -> object:
    """``ctrl.step(m)``; an exception that is not an exodyn error (those keep their meaning:
    a :class:`ParameterError` is a usage error, ...) is raised as :class:`ControllerRaised`."""
    try:
        return ctrl.step(m)
    except ExodynError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of user code ends the run
        raise ControllerRaised(name, t, exc) from exc


def divergence(exc: Exception, t: float) -> tuple[str, SimulationError]:
    """(message, error) of a run that stopped at t (s) on ``exc``: a SimulationError as it
    is; a non-finite signal, a pose out of reach or an exception a controller raised is a
    divergence too (as run_python), with the cause kept."""
    if isinstance(exc, SimulationError):
        return str(exc), exc
    if isinstance(exc, ControllerRaised):
        error = SimulationError(f"t = {exc.t:.6f} s: {exc}")
        error.__cause__ = exc.cause
    else:
        error = SimulationError(f"t = {t:.6f} s: {type(exc).__name__}: {exc}")
        error.__cause__ = exc
    return str(error), error
