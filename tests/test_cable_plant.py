"""CablePlant FMU against its Modelica specification (rumoca) and against physics computed here,
independently of the model code: the materials' flow pressures (Prandtl punch), the cut force from
the fracture energy (Gent & Wang; Atkins), the wedge's plastic hardening, the series limit with the
conductor, permanent damage, Eq. 9 bending. The contact stiffness against a finite-element solution
is in test_cable_contact.py."""

import math
import re

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from conftest import fmu
from modelica import max_relative_error, simulate_modelica

# geometry: DESIGN.md row "conductor ACSR 150/20 (paper Table 1)"; materials and blade: variables.toml
T_INS, GAP, D_COND, D_CORE = 3.3e-3, 1e-3, 16.6e-3, 5.56e-3
D_STEEL, D_AL, E_STEEL, E_AL, E_INS = 1.85e-3, 2.78e-3, 200e9, 62e9, 0.25e9
NU_INS, NU_AL = 0.46, 0.33
SIGMA_Y_INS, SIGMA_Y_AL, G_C = 10e6, 160e6, 1500.0          # Pa, Pa, J/m^2 (Gent & Wang 1996)
L_EDGE, TIP_RADIUS, WEDGE = 10e-3, 10e-6, math.radians(30.0)
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
PHI = (1.0 + math.sqrt(5.0)) / 2.0

# what the sources give, computed here from first principles
PRANDTL = (2.0 + math.pi) / math.sqrt(3.0)                    # punch flow pressure / tensile yield (von Mises)
H_INS, H_AL = PRANDTL * SIGMA_Y_INS, PRANDTL * SIGMA_Y_AL
TIP_WIDTH = 2.0 * TIP_RADIUS * math.cos(WEDGE / 2)           # the rounded tip's contact width
F_CUT = L_EDGE * (G_C + H_INS * TIP_WIDTH)                   # energy balance: fracture + tip ploughing
WEDGE_HARDENING = 2.0 * H_INS * L_EDGE * math.tan(WEDGE / 2)  # dF/dp of a wedge flowing at H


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


def harness(x, v, **params):
    def modelica(value):
        return str(value).lower() if isinstance(value, bool) else repr(value)

    mods = ", ".join([f"x = {x!r}", f"v = {v!r}"] + [f"{k} = {modelica(val)}" for k, val in params.items()])
    return f"model CableHarness CablePlant plant({mods}); end CableHarness;"


def push(instance, xs, steps=2, h=1e-3, names=("f", "residue", "cut_depth", "plastic_depth", "conductor_damage",
                                                 "contact_pressure", "contact_width", "contact_stiffness", "layer")):
    """Move the blade through the positions xs, a few macro steps at each; the outputs after each."""
    rows = []
    for x in xs:
        instance.set("x", float(x))
        instance.step(h, steps)
        rows.append({name: instance.get(name) for name in names} | {"x": float(x)})
    return rows


# ---- FMU (fmpy.simulate_fmu) against the Modelica specification (rumoca) -----------------------------

CASES = {
    # blade in the gap: no contact at all
    "gap": dict(x=0.5e-3, params={}, outputs=["f", "depth", "cut_depth", "layer"]),
    # a shallow dent with cutting off: the wedge flows plastically at the insulation's flow pressure
    "dent": dict(x=GAP + 0.2e-3, params={"cutting": False}, outputs=["f", "plastic_depth", "contact_width", "layer"]),
    # 1.5 mm into the insulation, cutting on: the cut runs at F_cut
    "cut": dict(x=2.5e-3, params={}, outputs=["f", "cut_depth", "plastic_depth", "residue", "depth"]),
    # long span (bending in series), material scaled, seeded unevenness
    "cut_span": dict(x=2.5e-3, params={"span": 0.1, "stiffness_scale": 2.0, "seed": 3, "unevenness_amplitude": 0.2},
                     outputs=["f", "cut_depth", "depth", "bending_deflection"]),
    # blade 50 um past the conductor surface: cut through, the strands flow and are dented
    "conductor": dict(x=GAP + T_INS + 50e-6, params={},
                      outputs=["f", "cut_depth", "conductor_damage", "layer", "contact_stiffness", "contact_pressure"]),
    # the same with the blade rotating: the stripped length grows once the cut is through
    # (rumoca 0.10.2 fails its own sampler consistency check here below rtol 1e-8)
    "strip": dict(x=GAP + T_INS + 50e-6, params={"rotation_speed": 2.0}, outputs=["stripped_length", "f"],
                  rtol=1e-8),
}


@pytest.mark.parametrize("case", list(CASES))
def test_matches_modelica(case):
    c = CASES[case]
    stop, dt = 0.2, 1e-3
    ref = simulate_modelica(harness(c["x"], 0.0, **c["params"]), "CableHarness", stop, dt, rtol=c.get("rtol", 1e-9))
    res = simulate_fmu(fmu("CablePlant"), stop_time=stop, output_interval=dt,  # dt: communication step
                       start_values={"x": c["x"], **c["params"]}, output=c["outputs"])
    for name in c["outputs"]:
        reference = np.interp(res["time"], ref["time"], ref[f"plant.{name}"])
        if case == "strip" and name == "stripped_length":
            # once through, both strip at rotation x pitch; rumoca 0.10.2 propagates the chained discrete
            # changes of the first sample instants (dent, then cut through) 0.3 ms later than the FMU, so
            # the lengths keep that offset: compare the increments after 1 ms
            late = res["time"] >= 1e-3
            assert max_relative_error(np.diff(res[name][late]), np.diff(reference[late])) <= 1e-6
            continue
        if case == "gap":
            assert np.all(res[name] == 0.0) and np.all(reference == 0.0), name
        else:
            assert max_relative_error(res[name][1:], reference[1:]) <= 1e-6, name
    if case == "conductor":
        assert res["layer"][-1] == 2 and res["conductor_damage"][-1] > 10e-6


# ---- physics checks independent of the model code -----------------------------------------------------

def test_calculated_constants_from_the_sources(fmu_instance):
    s = fmu_instance("CablePlant")
    assert s.get("tip_width") == pytest.approx(TIP_WIDTH, rel=1e-12)
    assert s.get("insulation_flow_pressure") == pytest.approx(H_INS, rel=1e-12)        # 29.7 MPa
    assert s.get("conductor_flow_pressure") == pytest.approx(H_AL, rel=1e-12)          # 475 MPa
    assert s.get("cutting_resistance") == pytest.approx(F_CUT, rel=1e-12)              # 20.7 N
    assert 15.0 < F_CUT < 30.0


def test_cut_runs_at_the_fracture_force_and_the_layer_never_exceeds_its_strength(fmu_instance):
    s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0)
    rows = push(s, GAP + np.arange(5e-6, T_INS - 60e-6, 20e-6))
    forces = np.array([r["f"] for r in rows])
    pressures = np.array([r["contact_pressure"] for r in rows])
    assert np.all(pressures <= H_INS * (1 + 1e-9))                 # never above the flow pressure
    assert np.all(forces <= F_CUT * (1 + 1e-9))
    cutting = [r for r in rows if r["cut_depth"] > 0]
    assert len(cutting) > 100
    # steady cutting: the force is the energy balance's; the cut follows the blade, plus what the
    # thinning residue gives back of its elastic compression F_cut C(r)
    assert all(r["f"] == pytest.approx(F_CUT, rel=1e-6) for r in cutting[1:])
    compression = [F_CUT * (layer_compliance(r["residue"], r["contact_width"], E_INS, NU_INS)
                            + layer_compliance(D_AL, r["contact_width"] + r["residue"], E_AL, NU_AL)) for r in cutting[1:]]
    advance = np.diff([r["cut_depth"] for r in cutting[1:]])
    assert np.allclose(advance, 20e-6 - np.diff(compression), rtol=1e-3)
    assert np.all(advance > 20e-6)
    # the wedge's dent before the cut starts: F = H L w(p) = H L (w0 + 2 p tan(beta)) at G_c = 2 H p tan(beta)
    p_star = G_C / (2 * H_INS * math.tan(WEDGE / 2))
    assert cutting[-1]["plastic_depth"] == pytest.approx(p_star, rel=1e-9)
    assert cutting[-1]["contact_width"] == pytest.approx(TIP_WIDTH + 2 * p_star * math.tan(WEDGE / 2), rel=1e-9)


@pytest.mark.parametrize("scale", [1.0, 4.0])
def test_dent_without_cutting_hardens_like_a_flowing_wedge(fmu_instance, scale):
    s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0, cutting=False, stiffness_scale=scale)
    rows = push(s, GAP + np.arange(50e-6, 1.5e-3, 50e-6))
    loaded = [r for r in rows if r["plastic_depth"] > 0][2:]
    for r in loaded:  # on the flow surface: F = kappa H L (w0 + 2 p tan(beta))
        width = TIP_WIDTH + 2 * r["plastic_depth"] * math.tan(WEDGE / 2)
        assert r["f"] == pytest.approx(scale * H_INS * L_EDGE * width, rel=1e-9)
        assert r["contact_pressure"] <= scale * H_INS * (1 + 1e-9)
        assert r["cut_depth"] == 0.0
    slope = np.diff([r["f"] for r in loaded]) / 50e-6
    # the force-displacement slope: the plastic hardening in series with the elastic contact (which
    # stiffens as the dent widens, so a little above the plain series value), never above the hardening
    elastic = np.array([1.0 / (1.0 / r["contact_stiffness"] - 1.0 / (scale * WEDGE_HARDENING)) for r in loaded[1:]])
    series = 1.0 / (1.0 / (scale * WEDGE_HARDENING) + 1.0 / elastic)
    assert np.all(slope > series) and np.all(slope < 1.05 * series)
    assert np.all(slope < scale * WEDGE_HARDENING)


def test_unloading_is_elastic_and_the_dent_stays(fmu_instance):
    s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0, cutting=False)
    push(s, GAP + np.arange(50e-6, 0.6e-3, 50e-6))
    top = push(s, [GAP + 0.6e-3])[-1]
    x_back = GAP + 0.6e-3 - 2e-6
    back = push(s, [x_back])[-1]
    assert back["plastic_depth"] == top["plastic_depth"]            # nothing recovers plastically
    k_unload = (top["f"] - back["f"]) / 2e-6
    assert k_unload == pytest.approx(back["contact_stiffness"], rel=1e-3)
    assert k_unload > 3 * WEDGE_HARDENING                           # much stiffer than the loading branch
    gone = push(s, [GAP + top["plastic_depth"] - 1e-6])[-1]         # above the dent's bottom: free
    assert gone["f"] == 0.0 and gone["layer"] == 0 and gone["plastic_depth"] == top["plastic_depth"]


def layer_compliance(h, w, modulus, nu, length=L_EDGE):
    """The README's layer law (thin limit M/h, thick limit the 2D punch's logarithm), written here."""
    if h <= 0:
        return 0.0
    e_plane = modulus / (1 - nu**2)
    m = modulus * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    c = 0.78962 + 1.72943 * nu - 4.93533 * nu**2
    rho = h / w
    return math.log(1 + math.pi * e_plane / m * rho + math.exp(2 * c) * rho**2) / (math.pi * e_plane * length)


@pytest.mark.parametrize("span", [0.0, 0.05])
def test_stiffness_never_exceeds_the_series_limit_with_the_conductor(fmu_instance, span):
    """Through the whole cut (and past the conductor) the tangent stiffness stays below that of the
    conductor and the bending spring alone: the residue is in series, it can only soften."""
    s = fmu_instance("CablePlant", span=span, unevenness_amplitude=0.0)
    k_bend = s.get("k_bend") if span > 0 else math.inf
    rows = push(s, GAP + np.concatenate([np.arange(5e-6, T_INS - 200e-6, 50e-6), np.arange(T_INS - 200e-6, T_INS, 2e-6),
                                         T_INS + np.arange(0.0, 20e-6, 0.1e-6)]))
    assert rows[-1]["layer"] == 2
    for r in rows:
        width_conductor = r["contact_width"] + r["residue"] if r["residue"] > 0 else r["contact_width"]
        limit = 1.0 / (layer_compliance(D_AL, width_conductor, E_AL, NU_AL) + 1.0 / k_bend)
        assert r["contact_stiffness"] <= limit * (1 + 1e-9), r
    # elastic on the bare metal: the jump a detector sees, from 0 (cutting) to the series limit itself
    on_metal = [r for r in rows if r["layer"] == 2 and r["conductor_damage"] == 0.0]
    assert on_metal and all(r["contact_stiffness"] == pytest.approx(
        1.0 / (layer_compliance(D_AL, r["contact_width"], E_AL, NU_AL) + 1.0 / k_bend), rel=1e-6) for r in on_metal)
    assert on_metal[0]["contact_stiffness"] > (1e8 if span == 0 else 4e6)


def test_conductor_touched_below_its_flow_pressure_is_not_damaged(fmu_instance):
    s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0)
    rows = push(s, GAP + np.append(np.arange(5e-6, T_INS, 10e-6), T_INS + 0.2e-6))
    assert rows[-1]["layer"] == 2 and rows[-1]["residue"] == 0.0 and rows[-1]["conductor_damage"] == 0.0
    x_through = rows[-1]["x"]
    # press on the bare metal in 0.05 um steps: elastic (no damage) until f / (L w) reaches H_al
    rows = push(s, x_through + np.arange(0.05e-6, 3e-6, 0.05e-6))
    for before, r in zip(rows, rows[1:]):
        assert r["contact_pressure"] <= H_AL * (1 + 1e-9)
        if r["conductor_damage"] > before["conductor_damage"]:  # the dent grows only at the flow pressure
            assert r["contact_pressure"] >= H_AL * (1 - 1e-6)
    elastic = [r for r in rows if r["conductor_damage"] == 0.0]
    damaged = [r for r in rows if r["conductor_damage"] > 0.0]
    assert elastic and damaged
    assert max(r["f"] for r in elastic) < H_AL * L_EDGE * rows[0]["contact_width"] * (1 + 1e-9)
    # the dent is permanent: back off, the damage stays; a lighter touch adds none
    dent = damaged[-1]["conductor_damage"]
    back = push(s, [x_through - 50e-6, x_through + 1e-6])
    assert all(r["conductor_damage"] == dent for r in back)


def test_stripping_only_where_the_cut_is_through():
    rotation, pitch = 2.0, 5e-3
    res = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-3,
                       start_values={"x": GAP + T_INS + 5e-6, "rotation_speed": rotation},
                       output=["residue", "stripped_length"])
    through = res["residue"] <= 5e-5
    assert through[-1]
    rate = np.diff(res["stripped_length"]) / np.diff(res["time"])
    assert np.allclose(rate[through[:-1] & through[1:]], rotation * pitch, rtol=1e-9)
    # held 0.3 mm short of the conductor: a groove, never through, nothing stripped
    res = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-2,
                       start_values={"x": GAP + T_INS - 0.3e-3, "rotation_speed": rotation},
                       output=["stripped_length", "residue"])
    assert np.all(res["stripped_length"] == 0.0) and np.all(res["residue"] > 0.2e-3)


def test_a_slow_cut_strips_less(fmu_instance):
    """The rotating blade strips only where the cut is through: fed at 4 or at 8 mm/s through the
    insulation while rotating from the start, the slower feed is through later and strips less, by
    rotation x pitch x the delay."""
    rotation, pitch, h = 2.0, 5e-3, 1e-3
    lengths, through_at = {}, {}
    for speed in (4e-3, 8e-3):
        s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0, rotation_speed=rotation)
        x, t = 0.0, 0.0
        while t < 1.5 - 1e-12:
            x = min(x + speed * h, GAP + T_INS + 5e-6)
            s.set("x", x)
            s.step(h)
            t += h
            if speed not in through_at and s.get("residue") <= 5e-5:
                through_at[speed] = t
        lengths[speed] = s.get("stripped_length")
    assert lengths[4e-3] < lengths[8e-3]
    for speed in (4e-3, 8e-3):
        # (the through instant read at step ends: within one step of it)
        assert lengths[speed] == pytest.approx(rotation * pitch * (1.5 - through_at[speed]), abs=1.5 * rotation * pitch * h)


@pytest.mark.parametrize("thickness, span", [(3.3e-3, 10e-3), (2.5e-3, 0.2)])
def test_bending_stiffness_eq9(fmu_instance, thickness, span):
    s = fmu_instance("CablePlant", insulation_thickness=thickness, span=span)
    ei = bending_stiffness(thickness)
    assert s.get("EI") == pytest.approx(ei, rel=1e-12)
    assert s.get("k_bend") == pytest.approx(3 * ei / span**3, rel=1e-12)
    # the order of magnitude of an ACSR 150/20 (fully bonded strands): ~180 N m^2
    assert 150.0 < s.get("EI") < 200.0


def test_bending_in_series(fmu_instance):
    x = GAP + 0.2e-3
    rigid = fmu_instance("CablePlant", x=x, span=0.0, cutting=False, unevenness_amplitude=0.0)
    bent = fmu_instance("CablePlant", x=x, span=0.05, cutting=False, unevenness_amplitude=0.0)
    f = bent.get("f")
    assert bent.get("bending_deflection") == pytest.approx(f / bent.get("k_bend"), rel=1e-12)
    assert bent.get("depth") == pytest.approx(0.2e-3 - f / bent.get("k_bend"), rel=1e-12)
    assert rigid.get("bending_deflection") == 0.0 and rigid.get("depth") == pytest.approx(0.2e-3, rel=1e-12)


def test_stiffness_scale_step_scales_the_material_at_once(fmu_instance):
    s = fmu_instance("CablePlant", cutting=False, span=0.0, unevenness_amplitude=0.0)
    push(s, GAP + np.arange(20e-6, 0.3e-3, 20e-6))
    before = push(s, [GAP + 0.3e-3 - 1e-6])[-1]                    # just unloaded: elastic
    s.set("stiffness_scale", 10.0)
    after = {name: s.get(name) for name in ("f", "contact_pressure", "contact_stiffness")}   # feedthrough
    # the elastic deflection is held: the force rises with the stiffer layer (the spike is physics)
    assert after["f"] > 5 * before["f"]
    assert after["contact_pressure"] <= 10 * H_INS * (1 + 1e-9)
    assert after["contact_stiffness"] > 5 * before["contact_stiffness"]
    # refused by the FMU (fmi2Error naming the variable); nothing changes
    for name, value, reason in [("insulation_yield_stress", 1e7, "cannot be set after initialization"),
                                ("stiffness_scale", -1.0, "must be > 0")]:
        with pytest.raises(FMICallException) as info:
            s.set(name, value)
        assert (info.value.function, info.value.status) == ("fmi2SetReal", fmi2Error)
        assert f"'{name}'" in s.messages[-1][1] and reason in s.messages[-1][1], s.messages
    assert s.get("stiffness_scale") == 10.0


def unevenness_shape(s, seed=1, wavelength=0.8e-3):
    return sum(math.sin(2 * math.pi * s / (wavelength / PHI**k) + seed * (k + 1) * GOLDEN_ANGLE)
               for k in range(3)) / 3.0


def test_unevenness_scales_the_cut_force_along_the_depth(fmu_instance):
    xs = GAP + np.arange(0.2e-3, 2.5e-3, 20e-6)
    s1 = fmu_instance("CablePlant", span=0.0, seed=1)
    s2 = fmu_instance("CablePlant", span=0.0, seed=2)
    rows1, rows2 = push(s1, xs), push(s2, xs)
    for rows, seed in ((rows1, 1), (rows2, 2)):
        cutting = [r for r in rows if r["cut_depth"] > 0][5:]
        expected = [F_CUT * (1 + 0.05 * unevenness_shape(r["x"] - GAP, seed=seed)) for r in cutting]
        assert np.allclose([r["f"] for r in cutting], expected, rtol=1e-9)
    assert max(abs(a["f"] - b["f"]) for a, b in zip(rows1, rows2)) > 0.01 * F_CUT


def test_macro_step_independence():
    """The history is committed at every 0.1 ms substep: the same run at macro steps 1e-4 and 1e-2 s."""
    start = {"x": GAP + T_INS + 20e-6, "stiffness_scale": 100.0}
    out = ["f", "cut_depth", "conductor_damage"]
    fine = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-4, start_values=start, output=out)
    coarse = simulate_fmu(fmu("CablePlant"), stop_time=0.5, output_interval=1e-2, start_values=start, output=out)
    assert len(fine) == 5001 and len(coarse) == 51
    for name in out:
        assert max_relative_error(coarse[name][1:], fine[name][::100][1:]) <= 1e-9, name


@pytest.mark.parametrize("name, value", [
    ("insulation_thickness", -1e-3), ("nu_insulation", 0.5), ("nu_aluminium", 0.0), ("span", -0.01),
    ("span", 0.5), ("unevenness_amplitude", 1.0), ("blade_wedge_angle", 3.2), ("blade_tip_radius", 0.0),
    ("insulation_fracture_energy", -1.0), ("steel_core_diameter", 20e-3),
])
def test_invalid_parameters_are_rejected(fmu_instance, name, value):
    failed, messages = fmu_instance("CablePlant", initialize=False).initialization_errors({name: value})
    assert failed
    # a message names the variable (as a word: not "x_max" within "x_max_reached") and its value
    assert any(re.search(rf"\b{name}\b", m) and f"{value:g}" in m for m in messages), messages


def _feed_through_the_layer(instance, h=1e-3):
    """The blade fed at 10 mm/s (10 um per 1 ms step) from the surface until the cut is through, then
    held 2 um back, as the force controller backs off when the force jumps at the break-through (the
    full operation did so): the outputs after each step."""
    rows, x, through = [], GAP, 0
    while through < 20:
        instance.set("x", float(x))
        instance.step(h)
        rows.append(instance.values("f", "cut_depth", "conductor_damage"))
        if through or instance.get("residue") == 0.0:
            x = x - 2e-6 if not through else x
            through += 1
        else:
            x += 10e-6
    return np.array(rows)


def test_the_default_substep_keeps_the_history_of_a_fine_reference(fmu_instance):
    """The history is committed at every substep end, with the blade held over the macro step: the
    substeps of one step iterate the commit at one position (the compliance frozen over each; an element
    that stops yielding, the cut at the break-through, hands the rest of the approach to the next one,
    the strands' dent, at the next commit). The default 0.1 ms (10 commits per 1 ms step) agrees with a
    1 us substep through the cut, the break-through and the dent of the strands within 1e-6 N and 1e-12 m
    (measured 1e-12 N and 0 m; 250 us: 1.6e-5 N); one commit per 1 ms step does not: the strands' dent of
    the break-through step is never committed once the blade backs off, and the force stays 330 N too
    high (why the substep is not the macro step; scripts/numerics_study.py)."""
    assert fmu_instance("CablePlant").get("solver_step") == 1e-4
    default = _feed_through_the_layer(fmu_instance("CablePlant", cutting=True))
    fine = _feed_through_the_layer(fmu_instance("CablePlant", cutting=True, solver_step=1e-6))
    coarse = _feed_through_the_layer(fmu_instance("CablePlant", cutting=True, solver_step=1e-3))
    assert fine[-1, 1] > T_INS - 0.1e-3 and fine[-1, 2] > 1e-6  # cut through, the strands dented
    assert np.max(np.abs(default[:, 0] - fine[:, 0])) <= 1e-6
    assert np.max(np.abs(default[:, 1:] - fine[:, 1:])) <= 1e-12
    assert np.max(np.abs(coarse[:, 0] - fine[:, 0])) > 100.0
