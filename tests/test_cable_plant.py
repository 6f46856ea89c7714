"""CablePlant FMU against its Modelica specification (rumoca) and against physics computed here,
independently of the model code (series springs, the stiffness jump, Eq. 9 bending stiffness)."""

import math
import re

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from conftest import fmu
from modelica import max_relative_error, simulate_modelica

# DESIGN.md rows: conductor ACSR 150/20 (paper Table 1), insulation/conductor contact, insulation cutting
T_INS, GAP, D_COND, D_CORE = 3.3e-3, 1e-3, 16.6e-3, 5.56e-3
K_INS, D_INS, K_COND, D_CONDUCTOR = 5e4, 20.0, 5e6, 200.0
F_CUT, C_CUT = 60.0, 1e4
# cable bending row: strands and moduli
D_STEEL, D_AL, E_STEEL, E_AL, E_INS = 1.85e-3, 2.78e-3, 200e9, 62e9, 0.25e9
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
PHI = (1.0 + math.sqrt(5.0)) / 2.0


def bending_stiffness(thickness=T_INS):
    """Paper Eq. 9 from the layers: strands about the cable axis, ring of n at radius r: n (I + A r^2 / 2)."""
    def strand(d):
        return math.pi * d**2 / 4.0, math.pi * d**4 / 64.0

    a_s, i_s = strand(D_STEEL)
    a_a, i_a = strand(D_AL)
    i_steel = i_s + 6 * (i_s + a_s * D_STEEL**2 / 2)              # 1 centre + 6 around it
    r1 = D_CORE / 2 + D_AL / 2                                     # 9 aluminium strands
    r2 = r1 + D_AL                                                 # 15 aluminium strands
    i_al = 9 * (i_a + a_a * r1**2 / 2) + 15 * (i_a + a_a * r2**2 / 2)
    i_ins = math.pi / 4 * ((D_COND / 2 + thickness) ** 4 - (D_COND / 2) ** 4)
    return E_STEEL * i_steel + E_AL * i_al + E_INS * i_ins


def unevenness_shape(s, seed=1, wavelength=0.8e-3):
    return sum(math.sin(2 * math.pi * s / (wavelength / PHI**k) + seed * (k + 1) * GOLDEN_ANGLE)
               for k in range(3)) / 3.0


def harness(x, v, **params):
    mods = ", ".join([f"x = {x!r}", f"v = {v!r}"] + [f"{k} = {val!r}" for k, val in params.items()])
    return f"model CableHarness CablePlant plant({mods}); end CableHarness;"


# ---- FMU (fmpy.simulate_fmu) against the Modelica specification (rumoca) -----------------------------

CASES = {
    # blade in the gap: no contact at all
    "gap": dict(x=0.5e-3, v=0.0, params={}, outputs=["f", "depth", "cut_depth", "layer"]),
    # blade 1.5 mm into the insulation, cutting on: the cut deepens until f falls to F_cut
    "insulation": dict(x=2.5e-3, v=0.0, params={}, outputs=["f", "cut_depth", "depth", "layer"]),
    # same, moving blade, long span (bending in series), stiffness and unevenness changed
    "insulation_span": dict(x=2.5e-3, v=1e-3, params={"span": 0.1, "stiffness_scale": 2.0, "seed": 3,
                                                       "unevenness_amplitude": 0.2},
                            outputs=["f", "cut_depth", "depth", "bending_deflection"]),
    # blade 50 um past the conductor surface: the insulation is cut through, the conductor is damaged
    "conductor": dict(x=GAP + T_INS + 50e-6, v=0.0, params={},
                      outputs=["f", "cut_depth", "conductor_damage", "depth", "layer", "contact_stiffness"]),
    # same with the blade rotating: the stripped length grows once the residue is below tolerance
    # (rumoca 0.10.2 fails its own sampler consistency check here at rtol 1e-10, so 1e-9)
    "strip": dict(x=GAP + T_INS + 50e-6, v=0.0, params={"rotation_speed": 2.0}, rtol=1e-9,
                  outputs=["stripped_length", "residue", "f"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_matches_modelica(case):
    c = CASES[case]
    stop, dt = 1.0, 1e-3
    ref = simulate_modelica(harness(c["x"], c["v"], **c["params"]), "CableHarness", stop, dt,
                            rtol=c.get("rtol", 1e-10))
    res = simulate_fmu(fmu("CablePlant"), stop_time=stop, output_interval=dt,  # dt: communication step
                       start_values={"x": c["x"], "v": c["v"], **c["params"]}, output=c["outputs"])
    for name in c["outputs"]:
        reference = np.interp(res["time"], ref["time"], ref[f"plant.{name}"])
        if case == "gap":
            assert np.all(res[name] == 0.0) and np.all(reference == 0.0), name
        else:
            assert max_relative_error(res[name], reference) <= 1e-4, name
    if case == "insulation":  # the cut moved the surface: f approaches F_cut from above
        assert res["f"][0] > 70.0 and F_CUT < res["f"][-1] < 60.5
        assert np.all(np.diff(res["cut_depth"]) >= 0.0)
    if case == "conductor":
        assert res["cut_depth"][-1] == pytest.approx(T_INS, rel=1e-12)
        assert res["conductor_damage"][-1] == pytest.approx(50e-6, rel=0.05)
        assert res["layer"][-1] == 2


# ---- physics checks independent of the model code -----------------------------------------------------

def test_series_spring_force(fmu_instance):
    span, delta = 0.05, 1e-3
    k_bend = 3 * bending_stiffness() / span**3
    s = fmu_instance("CablePlant", x=GAP + delta, span=span, cutting=False, unevenness_amplitude=0.0)
    k_series = K_INS * k_bend / (K_INS + k_bend)
    assert s.get("k_bend") == pytest.approx(k_bend, rel=1e-12)
    assert s.get("f") == pytest.approx(k_series * delta, rel=1e-12)
    assert s.get("bending_deflection") == pytest.approx(k_series * delta / k_bend, rel=1e-12)
    assert s.get("depth") == pytest.approx(delta - k_series * delta / k_bend, rel=1e-12)
    assert s.get("layer") == 1
    # with damping: f = k_series delta + d_insulation v
    s.set("v", 2e-3)
    assert s.get("f") == pytest.approx(k_series * delta + D_INS * 2e-3, rel=1e-12)
    # in the gap nothing, whatever the speed
    s.set("x", 0.9 * GAP)
    assert s.get("f") == 0.0 and s.get("layer") == 0
    # default unevenness: the stiffness is multiplied by 1 + 0.05 n(x - gap)
    s2 = fmu_instance("CablePlant", x=GAP + delta, span=0.0, cutting=False)
    assert s2.get("f") == pytest.approx(K_INS * (1 + 0.05 * unevenness_shape(delta)) * delta, rel=1e-12)


def test_stiffness_jump_at_the_conductor(fmu_instance):
    s = fmu_instance("CablePlant", cutting=False, span=0.0, unevenness_amplitude=0.0)
    x_c, h = GAP + T_INS, 1e-6
    force = {}
    for x in (x_c - h, x_c, x_c + h):
        s.set("x", x)
        force[x] = s.get("f")
    assert force[x_c] == pytest.approx(K_INS * T_INS, rel=1e-12)          # continuous at the surface
    k_below = (force[x_c] - force[x_c - h]) / h
    k_above = (force[x_c + h] - force[x_c]) / h
    assert k_below == pytest.approx(K_INS, rel=1e-6)
    assert k_above == pytest.approx(K_COND, rel=1e-6)
    assert k_above / k_below == pytest.approx(K_COND / K_INS, rel=1e-6)
    s.set("x", x_c + h)
    assert s.get("layer") == 2 and s.get("contact_stiffness") == pytest.approx(K_COND, rel=1e-12)
    assert s.get("conductor_damage") == pytest.approx(h, rel=1e-6)
    s.set("x", x_c - h)
    assert s.get("layer") == 1 and s.get("contact_stiffness") == pytest.approx(K_INS, rel=1e-12)


@pytest.mark.parametrize("thickness, span", [(3.3e-3, 10e-3), (2.5e-3, 0.2)])
def test_bending_stiffness_eq9(fmu_instance, thickness, span):
    s = fmu_instance("CablePlant", insulation_thickness=thickness, span=span)
    ei = bending_stiffness(thickness)
    assert s.get("EI") == pytest.approx(ei, rel=1e-12)
    assert s.get("k_bend") == pytest.approx(3 * ei / span**3, rel=1e-12)
    # the order of magnitude of an ACSR 150/20 (fully bonded strands): ~180 N m^2
    assert 150.0 < s.get("EI") < 200.0


def test_default_span_bending_is_small_and_span_zero_is_rigid(fmu_instance):
    x = GAP + T_INS + 20e-6
    rigid = fmu_instance("CablePlant", x=x, span=0.0, cutting=False, unevenness_amplitude=0.0)
    default = fmu_instance("CablePlant", x=x, cutting=False, unevenness_amplitude=0.0)
    f_rigid = K_INS * T_INS + K_COND * 20e-6
    assert rigid.get("f") == pytest.approx(f_rigid, rel=1e-12)
    assert rigid.get("bending_deflection") == 0.0
    assert 0.98 * f_rigid < default.get("f") < f_rigid  # 10 mm span: about 1 % softer at the conductor


def test_stiffness_scale_step_scales_force_at_once(fmu_instance):
    # rigid: f proportional to the local stiffness
    s = fmu_instance("CablePlant", x=GAP + 1e-3, cutting=False, span=0.0)
    s.step(1e-3, 10)
    f0 = s.get("f")
    s.set("stiffness_scale", 10.0)
    assert s.get("f") == pytest.approx(10.0 * f0, rel=1e-12)   # feedthrough: no step needed
    s.step(1e-3)
    assert s.get("f") == pytest.approx(10.0 * f0, rel=1e-12)
    s.set("stiffness_scale", 1.0)
    assert s.get("f") == pytest.approx(f0, rel=1e-12)
    # refused by the FMU (fmi2Error naming the variable), not by a typo here; nothing changes
    for name, value, reason in [("k_insulation", 1e5, "cannot be set after initialization"),  # fixed parameter
                                ("stiffness_scale", -1.0, "must be > 0")]:
        with pytest.raises(FMICallException) as info:
            s.set(name, value)
        assert (info.value.function, info.value.status) == ("fmi2SetReal", fmi2Error)
        assert f"'{name}'" in s.messages[-1][1] and reason in s.messages[-1][1], s.messages
    assert (s.get("k_insulation"), s.get("stiffness_scale")) == (K_INS, 1.0)
    assert s.get("f") == pytest.approx(f0, rel=1e-12)


def test_stiffness_scale_step_with_cutting_cuts_a_groove(fmu_instance):
    s = fmu_instance("CablePlant", x=GAP + 1e-3)
    s.step(1e-3, 1000)                                 # settle: f approaches F_cut
    cut0 = s.get("cut_depth")
    s.set("stiffness_scale", 10.0)
    assert s.get("f") > 5 * F_CUT                      # the tenfold spike is physics
    s.step(1e-3, 1000)
    assert s.get("cut_depth") > cut0 and s.get("f") == pytest.approx(F_CUT, abs=1.0)


def test_unevenness_is_deterministic_and_seeded(fmu_instance):
    xs = GAP + np.linspace(0.1e-3, 3.0e-3, 60)

    def forces(**params):
        s = fmu_instance("CablePlant", cutting=False, span=0.0, **params)
        out = []
        for x in xs:
            s.set("x", x)
            out.append(s.get("f"))
        return np.array(out)

    flat = forces(unevenness_amplitude=0.0)
    a = forces(seed=1)
    b = forces(seed=1)
    c = forces(seed=2)
    assert np.array_equal(a, b)
    assert np.max(np.abs(a - c)) / np.max(a) > 1e-3
    ratio = a / flat
    assert np.all(np.abs(ratio - 1.0) <= 0.05 + 1e-12) and np.std(ratio) > 0.005
    expected = 1.0 + 0.05 * np.array([unevenness_shape(x - GAP, seed=2) for x in xs])
    assert np.allclose(c / flat, expected, rtol=1e-12)


def test_cutting_off_keeps_the_groove_empty():
    res = simulate_fmu(fmu("CablePlant"), stop_time=1.0, output_interval=1e-2,
                       start_values={"x": GAP + T_INS + 50e-6, "cutting": False},
                       output=["f", "cut_depth", "residue"])
    assert np.all(res["cut_depth"] == 0.0) and np.all(res["residue"] == T_INS)
    assert res["f"][-1] > 200.0


def test_stripped_length_grows_only_after_cut_through():
    rotation, pitch = 2.0, 5e-3
    res = simulate_fmu(fmu("CablePlant"), stop_time=1.0, output_interval=1e-3,
                       start_values={"x": GAP + T_INS + 50e-6, "rotation_speed": rotation},
                       output=["cut_depth", "residue", "stripped_length"])
    through = res["residue"] < 5e-5
    assert 0 < np.argmax(through) < len(through) - 100     # the cut goes through during the run
    assert np.all(res["stripped_length"][~through] == 0.0)
    t, length = res["time"][through], res["stripped_length"][through]
    rate = np.diff(length) / np.diff(t)
    assert np.allclose(rate[1:], rotation * pitch, rtol=1e-9)
    # insulation only: never through, nothing stripped
    res = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-2,
                       start_values={"x": GAP + 1e-3, "rotation_speed": rotation}, output=["stripped_length"])
    assert np.all(res["stripped_length"] == 0.0)


def test_macro_step_independence():
    """The internal 0.1 ms RK4 substep makes the result independent of the macro step 1e-4..1e-2 s,
    also at the conductor with stiffness_scale 100."""
    start = {"x": GAP + T_INS + 50e-6, "stiffness_scale": 100.0}
    out = ["f", "cut_depth", "conductor_damage"]
    # fmpy's simulateCS steps the FMU with the output interval as the communication step
    fine = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-4, start_values=start, output=out)
    coarse = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-2, start_values=start, output=out)
    assert len(fine) == 5001 and len(coarse) == 51
    for name in out:
        assert max_relative_error(coarse[name], fine[name][::100]) <= 1e-9, name


@pytest.mark.parametrize("name, value", [
    ("insulation_thickness", -1e-3), ("k_insulation", -5e4), ("k_conductor", 0.0), ("span", -0.01),
    ("span", 0.5), ("unevenness_amplitude", 1.0), ("c_cut", 0.0), ("steel_core_diameter", 20e-3),
])
def test_invalid_parameters_are_rejected(fmu_instance, name, value):
    failed, messages = fmu_instance("CablePlant", initialize=False).initialization_errors({name: value})
    assert failed
    # a message names the variable (as a word: not "x_max" within "x_max_reached") and its value
    assert any(re.search(rf"\b{name}\b", m) and f"{value:g}" in m for m in messages), messages


def test_conductor_damage_is_a_peak_hold(fmu_instance):
    s = fmu_instance("CablePlant", cutting=False, span=0.0)
    s.set("x", GAP + T_INS + 30e-6)
    assert s.get("conductor_damage") == pytest.approx(30e-6, rel=1e-9)
    s.step(1e-3, 5)
    s.set("x", GAP + T_INS - 0.5e-3)            # back into the insulation
    s.step(1e-3, 5)
    assert s.get("layer") == 1 and s.get("conductor_damage") == pytest.approx(30e-6, rel=1e-9)
    s.set("x", GAP + T_INS + 10e-6)             # a shallower touch does not lower the peak
    s.step(1e-3)
    assert s.get("conductor_damage") == pytest.approx(30e-6, rel=1e-9)
