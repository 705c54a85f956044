"""The walking metrics (exodyn/walking/metrics.py, docs/design.md §10.4) on synthetic signals
whose figures are known in closed form, and the supply energy against the plant's own integral:

* per phase and per stride, L2 and peak of sinusoids over whole periods (A / sqrt 2 and A) and
  of constants; strides between the left touch-downs, with their start and end;
* transition spikes: an exponential kick of known height after an event, a larger bump just
  outside the 50 ms window ignored, the sign of a drop kept;
* the supply energy: a held command at held pressures (P_s kq u sqrt(P_s - P) T, the rod side
  for u < 0), a pressure ramp (the integral of sqrt in closed form), each stride's share; and
  on the walking plant itself (Python reference, 30 ms of double support under a varying
  command): the metric from the 1 ms samples against the integral of P_s Q_s at a 0.2 ms RK4
  step with Q_s from the plant's own chamber balance (Q1 = V1/beta dP1/dt + A1 dx_L/dt);
* the phase disagreement's fraction, longest interval and count; saturation's fraction and
  its threshold (the stance leg's SATURATION_FRACTION); the table's new rows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from exodyn.hydraulics import HydraulicParams
from exodyn.walking.metrics import SPIKE_WINDOW, supply_energy, supply_flow, walking_metrics
from sim.results.metrics import SATURATION_FRACTION

DT = 1e-3
N = 1001  # t = 0 .. 1 s
T = np.arange(N) * DT
HYD = HydraulicParams(flow_gain=1.5e-8, tank_pressure=1.0e6)


def _signals(**changes) -> dict[str, np.ndarray]:
    """A 1 s walking log: double support [0, 0.2), left support [0.2, 0.6), right [0.6, 1]."""
    mode = np.where(T < 0.2 - 1e-12, 0, np.where(T < 0.6 - 1e-12, 1, 2)).astype(float)
    s = {
        "t": T,
        "mode": mode,
        "F_back": np.zeros((N, 2)),
        "F_foot_left": np.zeros((N, 2)),
        "F_foot_right": np.zeros((N, 2)),
        "grf_left": np.tile([200.0, 10.0], (N, 1)),
        "grf_right": np.tile([200.0, 10.0], (N, 1)),
        "u": np.zeros((N, 4)),
        "u_cmd": np.zeros((N, 4)),
        "tau_wearer": np.zeros((N, 2)),
        "drift": np.zeros(N),
        "P1": np.full((N, 4), 5e6),
        "P2": np.full((N, 4), 5e6),
    }
    s.update(changes)
    return s


def _parameters(h: HydraulicParams = HYD) -> dict:
    from exodyn.config import as_plain_dict

    return {"plant": {"hydraulics": as_plain_dict(h)}}


def _event(t: float, kind: str, foot: str, **extra) -> dict:
    return {"time": t, "kind": kind, "foot": foot, "impact_loss": 0.0, **extra}


def test_phase_l2_and_peak_of_sinusoids_over_whole_periods() -> None:
    k = np.arange(N)
    A, B, C = 40.0, 25.0, 7.0
    fb = np.zeros((N, 2))
    fb[:, 0] = A * np.sin(2 * np.pi * (k - 200) / 100)  # 4 periods in left support
    fb[k < 200, 0] = C  # a constant in double support
    fr = np.zeros((N, 2))
    fr[:, 1] = B * np.sin(2 * np.pi * (k - 200) / 100)  # the swing (right) strap
    m = walking_metrics(_signals(F_back=fb, F_foot_right=fr))
    left = m.phases["left"]
    assert left["time"] == pytest.approx(0.4, abs=1e-12)
    assert left["force_back"]["l2"] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert left["force_back"]["max"] == pytest.approx(A, rel=1e-12)
    assert left["force_foot"]["l2"] == pytest.approx(B / math.sqrt(2), rel=1e-12)
    assert m.phases["double"]["force_back"] == {"l2": pytest.approx(C), "max": C}
    assert m.phases["double"]["force_foot"] == {"l2": None, "max": None}
    assert set(m.phases["right"]) == {"time", "force_back", "force_foot"}


def test_strides_are_delimited_by_the_left_touch_downs() -> None:
    fb = np.zeros((N, 2))
    fb[:, 1] = np.where(T < 0.5005, 3.0, 8.0)  # 3 N in the first stride, 8 N in the second
    events = [
        _event(0.1005, "touch-down", "left", landing_error=-2e-3),
        _event(0.3, "touch-down", "right", landing_error=5e-3),
        _event(0.5005, "touch-down", "left", landing_error=1e-3),
        _event(0.9005, "touch-down", "left", landing_error=-4e-3),
    ]
    m = walking_metrics(_signals(F_back=fb), events=events)
    assert [(s["start"], s["end"]) for s in m.per_stride] == [(0.1005, 0.5005), (0.5005, 0.9005)]
    first, second = m.per_stride
    assert first["left"]["force_back"]["l2"] == pytest.approx(3.0, rel=1e-14)
    assert second["right"]["force_back"]["l2"] == pytest.approx(8.0, rel=1e-14)
    # samples t in [0.101, 0.5]: double 0.101..0.199, left 0.2..0.5
    assert first["double"]["time"] == pytest.approx(0.099, abs=1e-12)
    assert first["left"]["time"] == pytest.approx(0.301, abs=1e-12)
    assert first["right"]["force_back"] == {"l2": None, "max": None}
    assert first["landing_error"] == pytest.approx(5e-3) and second["landing_error"] == 4e-3
    le = m.landing_error
    assert le["max"] == 5e-3 and le["mean"] == pytest.approx(3e-3)
    assert [d["error"] for d in le["touch_downs"]] == [-2e-3, 5e-3, 1e-3, -4e-3]


def test_a_transition_spike_is_the_peak_change_within_the_window() -> None:
    te, tau, kick = 0.3004, 0.008, 30.0
    after = T >= te
    back = np.full(N, 10.0)
    back[after] += kick * np.exp(-(T[after] - te) / tau)
    back[np.abs(T - (te + SPIKE_WINDOW + 0.005)) < 1e-9] += 100.0  # outside the window
    foot = np.full(N, 50.0)
    foot[after] -= 20.0  # a drop of the lifted foot's strap
    fb = np.column_stack([np.zeros(N), back])
    fl = np.column_stack([foot * 0.6, foot * 0.8])  # |F_f| = foot
    events = [_event(te, "lift-off", "left"), _event(1.0005, "touch-down", "left")]
    m = walking_metrics(_signals(F_back=fb, F_foot_left=fl), events=events)
    spike = m.transition_spikes[0]
    first = math.ceil((te - 1e-12) / DT) * DT  # the first sample at or after te
    assert spike["kind"] == "lift-off" and spike["foot"] == "left"
    assert spike["force_back"] == pytest.approx(kick * math.exp(-(first - te) / tau), rel=1e-12)
    assert spike["force_foot"] == pytest.approx(-20.0, rel=1e-12)
    assert m.transition_spikes[1]["force_back"] is None  # no sample after it


def test_supply_flow_is_the_orifice_flow_from_the_supply_port() -> None:
    kq, ps = HYD.flow_gain, HYD.supply_pressure
    assert supply_flow(2.0, 4e6, 7e6, HYD) == pytest.approx(kq * 2.0 * math.sqrt(ps - 4e6))
    assert supply_flow(-3.0, 4e6, 7e6, HYD) == pytest.approx(kq * 3.0 * math.sqrt(ps - 7e6))
    assert supply_flow(0.0, 4e6, 7e6, HYD) == 0.0
    # a chamber above the supply pushes oil back: negative
    assert supply_flow(1.0, ps + 4e5, 7e6, HYD) == pytest.approx(-kq * math.sqrt(4e5))


def test_supply_energy_at_a_held_command_and_held_pressures() -> None:
    kq, ps = HYD.flow_gain, HYD.supply_pressure
    u = np.tile([2.0, -3.0, 0.0, 5.0], (N, 1))
    p1 = np.tile([4e6, 6e6, 5e6, 9e6], (N, 1))
    p2 = np.tile([6e6, 2e6, 5e6, 1e6], (N, 1))
    q = kq * (2.0 * math.sqrt(ps - 4e6) + 3.0 * math.sqrt(ps - 2e6) + 5.0 * math.sqrt(ps - 9e6))
    events = [_event(0.1005, "touch-down", "left"), _event(0.7505, "touch-down", "left")]
    m = walking_metrics(_signals(u=u, P1=p1, P2=p2), parameters=_parameters(), events=events)
    assert m.supply_energy == pytest.approx(ps * q * 1.0, rel=1e-12)
    assert m.energy_per_stride == [pytest.approx(ps * q * 0.65, rel=1e-12)]
    assert walking_metrics(_signals(u=u, P1=p1, P2=p2)).supply_energy is None  # no parameters


def test_supply_energy_over_a_pressure_ramp() -> None:
    # P1 = Pa + r t with u = 4 V held: E = Ps kq u (2 / (3 r)) [(Ps - Pa)^1.5 - (Ps - Pa - r)^1.5]
    kq, ps, u0, pa, r = HYD.flow_gain, HYD.supply_pressure, 4.0, 2e6, 6e6
    p1 = np.zeros((N, 4))
    p1[:, 0] = pa + r * T
    u = np.zeros((N, 4))
    u[:, 0] = u0
    exact = ps * kq * u0 * 2.0 / (3.0 * r) * ((ps - pa) ** 1.5 - (ps - pa - r) ** 1.5)
    e = supply_energy(T, p1, np.full((N, 4), 5e6), u, HYD, held=True)
    assert e[-1] == pytest.approx(exact, rel=1e-7)
    assert np.all(np.diff(e) > 0)


def test_supply_energy_equals_the_plants_own_integral_over_a_fine_step() -> None:
    from sim.model.setup import as_scenario, build_setup

    plant = build_setup(as_scenario("walk").with_duration(0.05), "walk-pd").plant
    hp = plant.hydraulics
    assert not hp.has_spool and hp.internal_leakage == 0.0 and hp.air_fraction == 0.0
    cyls = plant.actuators.cylinders
    beta, ps = hp.bulk_modulus, hp.supply_pressure

    def balance_flow(t: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float]:
        """The state rate and P_s sum Q_s from the chamber balance of the plant's rate."""
        o = plant.evaluate(t, x, u)
        act = o.actuators
        total = 0.0
        for i, c in enumerate(cyls):
            v1, v2 = c.volumes(act.x_l[i])
            if u[i] >= 0.0:  # supply to the cap side: Q1 = V1/beta dP1/dt + A1 dx_L/dt
                total += v1 / beta * act.dp1[i] + c.A1 * act.dx_l[i]
            else:  # to the rod side: Q2 = V2/beta dP2/dt - A2 dx_L/dt
                total += v2 / beta * act.dp2[i] - c.A2 * act.dx_l[i]
        return o.rate, ps * total

    n_periods, sub = 30, 5
    h = DT / sub
    x = plant.initial_state(0.0)
    fine = 0.0
    t_log, p1, p2, us = [], [], [], []
    for k in range(n_periods + 1):
        t = k * DT
        u = 2.5 * np.sin(2 * np.pi * 25.0 * t + np.array([0.0, 1.5, 3.0, 4.5]))
        t_log.append(t)
        p1.append(x[18:22].copy())
        p2.append(x[22:26].copy())
        us.append(u)
        if k == n_periods:
            break
        for j in range(sub):
            tj = t + j * h
            k1, e1 = balance_flow(tj, x, u)
            k2, e2 = balance_flow(tj + h / 2, x + h / 2 * k1, u)
            k3, e3 = balance_flow(tj + h / 2, x + h / 2 * k2, u)
            k4, e4 = balance_flow(tj + h, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            fine += h / 6 * (e1 + 2 * e2 + 2 * e3 + e4)
    assert plant.mode(x) == 0  # no event in the horizon
    p1, p2, us = np.array(p1), np.array(p2), np.array(us)
    e = supply_energy(np.array(t_log), p1, p2, us, hp, held=True)
    # the left Riemann sum of the samples (no trapezoid): what the metric improves on
    left = sum(
        ps * DT * sum(supply_flow(us[k, i], p1[k, i], p2[k, i], hp) for i in range(4))
        for k in range(n_periods)
    )
    print(
        f"supply energy over 30 ms: metric {e[-1]:.6f} J, fine integral {fine:.6f} J "
        f"(rel {e[-1] / fine - 1:.2e}), left sum {left:.6f} J (rel {left / fine - 1:.2e})"
    )
    assert fine > 1.0
    assert e[-1] == pytest.approx(fine, rel=1e-3)
    assert abs(left / fine - 1) > 10 * abs(e[-1] / fine - 1)


def test_phase_disagreement_fraction_longest_and_count() -> None:
    mode = _signals()["mode"]
    est = mode.copy()
    est[100:110] = 1  # 10 samples in double support
    est[500:530] = 2  # 30 samples in left support
    for shape in ((N,), (N, 1)):
        m = walking_metrics(_signals(mode_estimate=est.reshape(shape)))
        d = m.phase_disagreement
        assert d["fraction"] == pytest.approx(0.040, rel=1e-12)
        assert d["longest"] == pytest.approx(0.030, rel=1e-12) and d["intervals"] == 2
    assert walking_metrics(_signals()).phase_disagreement is None
    assert walking_metrics(_signals(mode_estimate=mode)).phase_disagreement == {
        "fraction": 0.0,
        "longest": 0.0,
        "intervals": 0,
    }


@pytest.mark.parametrize("count, saturated", [(61, True), (50, False)])
def test_saturation_is_the_fraction_of_samples_over_the_limit(count: int, saturated: bool) -> None:
    u_cmd = np.zeros((N, 4))
    u_cmd[:count, 2] = 12.0
    u_cmd[:count, 3] = -11.0  # the same samples: counted once
    m = walking_metrics(_signals(u_cmd=u_cmd), valve_limit=10.0)
    assert m.saturation_fraction == pytest.approx(count / N, rel=1e-12)
    assert m.saturated is saturated and (count / N > SATURATION_FRACTION) is saturated
    assert walking_metrics(_signals(u_cmd=u_cmd)).saturated is None  # no limit given


def test_the_table_shows_the_new_figures() -> None:
    est = _signals()["mode"].copy()
    est[100:110] = 1
    events = [_event(0.1005, "touch-down", "left"), _event(0.9005, "touch-down", "left")]
    u = np.tile([2.0, -3.0, 0.0, 5.0], (N, 1))
    m = walking_metrics(
        _signals(u=u, mode_estimate=est),
        valve_limit=10.0,
        parameters=_parameters(),
        events=events,
    )
    rows = m.table().splitlines()
    assert rows[6].startswith("strides 1, supply energy per stride")
    assert "phase estimate off 1.00 % of the time (1 intervals, longest 0.010 s)" in rows[7]
    assert "valves saturated on 0.00 % of the samples" in rows[7]
    assert set(m.as_dict()) >= {
        "per_stride",
        "landing_error",
        "transition_spikes",
        "energy_per_stride",
        "phase_disagreement",
        "saturated",
        "status",
        "landing_error_max",
    }
