"""What a transparent exoskeleton asks of the ground (sim.analysis.walking_transparency): the
momentum balance it rests on, checked on the plant, and the gait's demand over a stride."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from exodyn.walking import WalkingModel
from sim.analysis.walking_transparency import (
    GRAVITY,
    centre_of_mass_path,
    transparency_line,
    transparent_demand,
)


@pytest.fixture(scope="module")
def walk():
    sc = sim.load_scenario("walk")
    o = sc.family_options
    return sc, WalkingModel(o.urdf, payload_mass=o.payload_mass), o.gait


def test_momentum_balance_on_the_plant_away_from_events(walk):
    """Ground + strap forces = M (c'' + g e_y) on a native run of walk-pd (the wearer's held
    angles add torques only): within 1.5 % of the force peak, 5 ms away from each event."""
    sc, model, _ = walk
    r = sim.simulate(sc, controller="walk-pd", duration=0.6, backend="native")
    s = r.signals
    q9 = np.asarray(s["q"])
    c = np.array([model.center_of_mass(model.configuration(x[:3], x[3:]))[:2] for x in q9])
    dt = 1e-3
    lhs = model.total_mass() * ((c[2:] - 2 * c[1:-1] + c[:-2]) / dt**2 + [0.0, GRAVITY])
    ext = sum(np.asarray(s[k])[:, ::-1] for k in ("grf_left", "grf_right"))  # (t, n) -> (x, y)
    ext = ext + sum(np.asarray(s[k]) for k in ("F_back", "F_foot_left", "F_foot_right"))
    t = np.asarray(s["t"])[1:-1]
    events = [e["time"] for e in r.meta["events"]]
    assert len(events) >= 2  # a lift-off and a touch-down inside the window
    keep = np.all(np.abs(t[:, None] - np.array(events)[None, :]) > 5e-3, axis=1)
    err = np.abs(lhs - ext[1:-1])[keep].max()
    assert err < 1.5e-2 * np.abs(ext).max()  # the second difference at the 1 ms log


def test_demand_over_a_stride(walk):
    """Over one stride the mean ground force is the weight (the centre of mass's velocity is
    periodic), the demand repeats stride after stride, and double support asks less than the
    single supports' peak."""
    sc, model, gait = walk
    T = float(gait.period)
    d1 = transparent_demand(model, gait, 2 * T, t_start=T)
    d2 = transparent_demand(model, gait, 3 * T, t_start=2 * T)
    mean = d1.force[:-1].mean(axis=0)  # one period, the end point excluded
    weight = d1.mass * GRAVITY
    assert abs(mean[0]) < 1e-6 * weight and mean[1] == pytest.approx(weight, rel=1e-6)
    assert np.allclose(d1.force, d2.force, rtol=0, atol=1e-6 * weight)
    single = d1.ratio[d1.mode != 0].max()
    assert d1.ratio_max == pytest.approx(single) and d1.ratio[d1.mode == 0].max() < single


def test_demand_equals_the_centre_of_mass_path_second_difference(walk):
    """G = M (c'' + g e_y) at a coarser step converges to the fine one (second order)."""
    _, model, gait = walk
    t0 = 0.15
    fine = transparent_demand(model, gait, t0 + 2e-3, dt=1e-3, t_start=t0)
    coarse = transparent_demand(model, gait, t0 + 4e-3, dt=2e-3, t_start=t0)
    h = 1e-4
    c = centre_of_mass_path(model, gait, np.array([t0 - h, t0, t0 + h]))
    ref = fine.mass * ((c[2] - 2 * c[1] + c[0]) / h**2 + [0.0, GRAVITY])
    e_fine = np.abs(fine.force[0] - ref).max()
    e_coarse = np.abs(coarse.force[0] - ref).max()
    assert e_fine < 1e-2 * np.abs(ref).max()
    assert e_coarse > 2.5 * e_fine  # about 4x for a second-order difference


def test_transparency_line_names_the_demand_and_mu(walk):
    sc, model, gait = walk
    line = transparency_line(sc)
    T = float(gait.period)
    d = transparent_demand(model, gait, 2 * T, t_start=T)
    assert f"{d.ratio_max:.3f}" in line and "mu = 0.8" in line
