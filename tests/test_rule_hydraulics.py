"""sim.analysis.rule_hydraulics and ``exodyn tune --hydraulics``: the gain rule's L1 assumptions checked
on hydraulic parameters, against closed forms (the ideal-valve loop's characteristic
polynomial, the air model's bulk modulus at tank pressure) and against re-tuned gains on either
side of each reported boundary."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path

import pytest

import exodyn.hydraulics
from arc.tuning import PAPER_INPUTS, GainRuleWarning, format_table, tune_gains
from exodyn.hydraulics import load_hydraulic_params
from sim.analysis.rule_hydraulics import check_rule_on_hydraulics, lowest_bulk_modulus
from sim.cli import main

PARAMS = Path(exodyn.hydraulics.__file__).parent / "params"
IDEAL = load_hydraulic_params("ideal")
REALISTIC = load_hydraulic_params("realistic")


def _gains(**changes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GainRuleWarning)
        return tune_gains(**{**PAPER_INPUTS, **changes})


def test_ideal_valve_loop_has_the_closed_form_double_pole():
    # ideal valve: den + num of L(z) = (z - 1)^2 + t_s (kp z - kp + Gamma3 t_s), kp = K4 beta_r;
    # the rule's K4 = 100, beta_r = 10, Gamma3 = 2.5e5 at t_s = 1 ms give z^2 - z + 0.25 =
    # (z - 0.5)^2: a double pole at 0.5
    g = _gains()
    assert (g.K4, g.beta_ratio, g.Gamma3) == (100.0, 10.0, 250000.0)
    check = check_rule_on_hydraulics(g, IDEAL, 1e-3)
    assert check.pole_radius == pytest.approx(0.5, abs=1e-7)  # a double root: sqrt(eps) level
    assert check.stable and check.warnings == ()
    # the rule's L1 is critically damped (Gamma3 = (kp/2)^2): a double pole at 1 - kp t_s / 2
    # at any period
    for dt in (2e-4, 5e-4, 1.5e-3):
        radius = abs(1.0 - 1000.0 * dt / 2.0)
        assert check_rule_on_hydraulics(g, IDEAL, dt).pole_radius == pytest.approx(radius, abs=1e-7)
    # xi_d3 = 2: kp = 2000 1/s; at 1 ms z^2 + (kp t_s - 2) z + (1 - kp t_s + Gamma3 t_s^2) =
    # z^2 - 0.75: poles +-sqrt(0.75)
    g2 = _gains(damping=(1.0, 1.414, 2.0))
    assert g2.K4 * g2.beta_ratio == 2000.0 and g2.Gamma3 == 250000.0
    radius = check_rule_on_hydraulics(g2, IDEAL, 1e-3).pole_radius
    assert radius == pytest.approx(math.sqrt(0.75), rel=1e-12)


def test_without_air_the_bulk_modulus_is_the_nominal_one():
    low, at = lowest_bulk_modulus(IDEAL)
    assert low == IDEAL.bulk_modulus
    assert IDEAL.tank_pressure <= at <= IDEAL.supply_pressure


def test_with_air_the_lowest_bulk_modulus_is_the_closed_form_at_tank_pressure():
    # docs/design.md §7: beta(P) = beta_e / (1 + eps (p0/P)^(1/n) (beta_e/(n P) - 1)),
    # p0 = 1e5 Pa, n = 1.4, increasing in P: lowest at P_t
    for eps in (1e-3, 1e-2, 0.05):
        params = dataclasses.replace(REALISTIC, air_fraction=eps)
        be, pt = params.bulk_modulus, params.tank_pressure
        expected = be / (1 + eps * (1e5 / pt) ** (1 / 1.4) * (be / (1.4 * pt) - 1))
        low, at = lowest_bulk_modulus(params)
        assert at == pytest.approx(pt, rel=1e-12)
        assert low == pytest.approx(expected, rel=1e-12)


def test_the_bulk_modulus_warning_and_its_remedy():
    g = _gains()
    realistic = check_rule_on_hydraulics(g, REALISTIC)  # 0.1 % air: 1.17e8 Pa > 7e7 Pa
    assert realistic.lowest_bulk_modulus > realistic.beta_emin and realistic.warnings == ()
    airy = dataclasses.replace(REALISTIC, air_fraction=0.01)  # 1 % air: 1.38e7 Pa
    check = check_rule_on_hydraulics(g, airy)
    assert check.lowest_bulk_modulus < check.beta_emin
    (message,) = [w for w in check.warnings if "bulk modulus" in w]
    ratio = float(message.rsplit("beta_e/beta_emin >= ", 1)[1].split()[0])
    assert ratio == pytest.approx(airy.bulk_modulus / check.lowest_bulk_modulus, rel=1e-3)
    # the remedy it names: with that ratio (rounded up) the bound holds
    fixed = check_rule_on_hydraulics(_gains(beta_ratio=math.ceil(ratio)), airy)
    assert fixed.lowest_bulk_modulus >= fixed.beta_emin
    assert not [w for w in fixed.warnings if "bulk modulus" in w]


def test_slowest_spool_is_the_stability_boundary():
    g = _gains()
    slowest = check_rule_on_hydraulics(g, REALISTIC).slowest_stable_valve
    assert 2 * math.pi * 200 < slowest < 2 * math.pi * 300  # docs/realistic_plant.md: 246 Hz
    for factor, stable in ((1.01, True), (0.99, False)):
        params = dataclasses.replace(REALISTIC, valve_bandwidth=slowest * factor)
        assert check_rule_on_hydraulics(g, params).stable is stable


def test_a_slow_spool_is_refused_with_the_inner_bandwidth_that_is_stable():
    g = _gains()
    slow = dataclasses.replace(REALISTIC, valve_bandwidth=2 * math.pi * 100)  # 100 Hz
    check = check_rule_on_hydraulics(g, slow)
    assert not check.stable and check.crossover is None
    (message,) = check.warnings
    assert "unstable" in message and "--bandwidth W1 W2" in message
    w3 = check.stable_inner_bandwidth
    assert w3 is not None and 0 < w3 < g.bandwidth[2]
    # the rule re-run with omega_d3 just below / above it: stable / unstable with this spool
    for factor, stable in ((0.999, True), (1.01, False)):
        bandwidth = (g.bandwidth[0], g.bandwidth[1], w3 * factor)
        assert check_rule_on_hydraulics(_gains(bandwidth=bandwidth), slow).stable is stable


def test_tune_hydraulics_prints_the_check_and_keeps_the_gains(capsys, tmp_path):
    assert main(["tune", "--from-leg"]) == 0
    plain = capsys.readouterr().out
    assert main(["tune", "--from-leg", "--hydraulics", "realistic"]) == 0
    out = capsys.readouterr()
    assert out.out.startswith(plain.rstrip("\n"))  # the gains table unchanged, then the check
    assert "hydraulics (realistic): the rule's L1 assumptions" in out.out
    assert "linear L1 loop at t_s = 0.001 s: stable" in out.out and out.err == ""
    assert main(["tune", "--from-leg", "--hydraulics", "realistic", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["hydraulics"]["source"] == "realistic" and data["hydraulics"]["stable"] is True
    assert data["hydraulics"]["valve_bandwidth"] == REALISTIC.valve_bandwidth
    # a slow spool in a file of one's own: the warning on stderr, exit 0 (the gains are valid)
    text = (PARAMS / "hydraulics_realistic.toml").read_text()
    slow = tmp_path / "slow.toml"
    slow.write_text(text.replace("valve_bandwidth = 3769.9111843077517", "valve_bandwidth = 600.0"))
    assert main(["tune", "--hydraulics", str(slow)]) == 0
    out = capsys.readouterr()
    assert "UNSTABLE" in out.out and "warning: with the spool omega_v = 600 rad/s" in out.err
    assert format_table(_gains()) in out.out


def test_tune_hydraulics_refuses_a_bad_file_naming_file_and_key(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    text = (PARAMS / "hydraulics.toml").read_text()
    bad.write_text(text.replace("bulk_modulus = 7.0e8", "bulk_modulus = -1.0"))
    assert main(["tune", "--hydraulics", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "key 'hydraulics.bulk_modulus' = -1.0 is out of range" in err
