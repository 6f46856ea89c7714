"""The cable's elastic contact stiffness against an independent finite-element solution (scikit-fem).

The CablePlant FMU's closed-form layer law (models_src/cable_plant/README.md) is checked against a
plane-strain finite-element model of what it approximates: a rigid frictionless flat punch of the
FMU's contact width on the remaining XLPE layer, bonded to an aluminium layer one strand diameter
thick on a rigid core. The FMU's edge is 0.2 mm short (test_cable_plant.SHORT), so that one depth
and one residue hold along it (the ring's bins carry the same law each over its own chord). At three
residues reached by cutting (1 mm, 100 um, 20 um) the FMU's tangent stiffness on elastic unloading
must agree within 20 %. The FE model shares nothing with the model code: mesh, material and boundary
conditions are set up here."""

import math

import numpy as np
import pytest
from skfem import Basis, BilinearForm, ElementTriP2, ElementVector, MeshTri, asm, condense, solve
from skfem.helpers import ddot, sym_grad, trace

from test_cable_plant import D_AL, E_AL, E_INS, GAP, NU_AL, NU_INS, SHORT, T_INS, push

L_EDGE = SHORT


def lame(modulus, nu):
    return modulus * nu / ((1 + nu) * (1 - 2 * nu)), modulus / (2 * (1 + nu))


def punch_stiffness_fe(width, residue, metal=D_AL, cells=40):
    """Force per displacement [N/m] of a rigid frictionless flat punch of `width` on `residue` of
    insulation over `metal` of aluminium on a rigid base (plane strain, times the edge length). Half the
    symmetric domain, 20 layer thicknesses wide (the bonded base confines the field to ~ the depth),
    graded toward the punch edge and the surface; P2 triangles."""
    half, depth = width / 2, metal + residue
    extent = max(20 * depth, 20 * width)
    xs = np.unique(np.concatenate([np.linspace(0, half, cells // 2), half - half * np.geomspace(1e-3, 1, cells // 2),
                                   half + np.geomspace(half * 1e-3, extent - half, cells)]))
    below = np.geomspace(min(half, residue) * 1e-3, residue, cells // 2)
    in_metal = metal - np.geomspace(min(half, metal) * 1e-3, metal, cells // 2) if metal > 0 else []
    ys = np.unique(np.concatenate([depth - np.concatenate([[0], below]), [metal], in_metal, [0.0]]))
    mesh = MeshTri.init_tensor(xs, np.clip(ys, 0, depth))
    basis = Basis(mesh, ElementVector(ElementTriP2()))
    lam_ins, mu_ins = lame(E_INS, NU_INS)
    lam_al, mu_al = lame(E_AL, NU_AL)

    @BilinearForm
    def elasticity(u, v, w):
        insulation = w.x[1] > metal
        lam = np.where(insulation, lam_ins, lam_al)
        mu = np.where(insulation, mu_ins, mu_al)
        eps_u, eps_v = sym_grad(u), sym_grad(v)
        return lam * trace(eps_u) * trace(eps_v) + 2 * mu * ddot(eps_u, eps_v)

    stiffness = asm(elasticity, basis)
    base = basis.get_dofs(lambda x: np.isclose(x[1], 0.0)).all()
    symmetry = basis.get_dofs(lambda x: np.isclose(x[0], 0.0)).all("u^1")
    punch = basis.get_dofs(lambda x: np.isclose(x[1], depth) & (x[0] <= half * (1 + 1e-9))).all("u^2")
    u = np.zeros(stiffness.shape[0])
    u[punch] = -1e-9                                     # 1 nm down, frictionless (u^1 free)
    u = solve(*condense(stiffness, np.zeros_like(u), x=u, D=np.unique(np.concatenate([base, symmetry, punch]))))
    force_per_length = -2 * (stiffness @ u)[punch].sum()
    return force_per_length / 1e-9 * L_EDGE


def elastic_state_at(fmu_instance, target_residue):
    """Cut down to about `target_residue`, then unload 0.5 um (elastic); the FMU's stiffness there,
    measured by the force difference over 10 nm of further unloading, with its residue and width."""
    s = fmu_instance("CablePlant", span=0.0, unevenness_amplitude=0.0, blade_edge_length=SHORT)
    x_cut = GAP + T_INS - target_residue
    rows = push(s, GAP + np.append(np.arange(5e-6, x_cut - GAP, 10e-6), x_cut - GAP))
    a, b = push(s, [x_cut - 0.5e-6, x_cut - 0.51e-6])
    assert a["f"] > b["f"] > 0 and a["cut_depth"] == b["cut_depth"] == rows[-1]["cut_depth"]
    return (a["f"] - b["f"]) / 0.01e-6, a


# The metal under the edge's middle (the head's angle 0, a crown there: strand_phase 0) lies below the
# crowns' circle by the crown's profile at the two bins' middles, 1 deg either side: s^2 / (2 rho_c),
# s = Rc 1 deg, rho_c = r_s / cos^2(lay) (the strand's section in the edge's plane)
VALLEY = (8.3e-3 * math.radians(1.0)) ** 2 / (2 * (D_AL / 2) / math.cos(math.atan(math.pi / 12)) ** 2)


@pytest.mark.parametrize("target_residue", [1e-3, 100e-6, 20e-6])
def test_contact_stiffness_matches_finite_elements(fmu_instance, target_residue):
    k_fmu, state = elastic_state_at(fmu_instance, target_residue)
    assert k_fmu == pytest.approx(state["contact_stiffness"], rel=1e-3)
    assert state["residue"] == pytest.approx(target_residue, abs=0.1 * target_residue + 3e-6)  # the cut lags the edge
    k_fe = punch_stiffness_fe(state["contact_width"], state["residue"] + VALLEY)
    print(f"residue {state['residue'] * 1e6:.1f} um, width {state['contact_width'] * 1e6:.1f} um: "
          f"FMU {k_fmu:.4g} N/m, FE {k_fe:.4g} N/m, ratio {k_fmu / k_fe:.3f}")
    assert k_fmu == pytest.approx(k_fe, rel=0.2), (k_fmu, k_fe)


def test_finite_element_model_converges_and_knows_the_thin_layer_limit():
    """The reference itself: mesh-converged, and on a layer much thinner than the punch it gives
    the constrained (oedometric) modulus M w / r of a thin bonded layer (Johnson 1985, sec. 5.9)."""
    coarse = punch_stiffness_fe(70e-6, 100e-6, cells=30)
    fine = punch_stiffness_fe(70e-6, 100e-6, cells=60)
    assert coarse == pytest.approx(fine, rel=0.01)
    width, residue = 2e-3, 20e-6
    m = E_INS * (1 - NU_INS) / ((1 + NU_INS) * (1 - 2 * NU_INS))
    k_layer = m * width / residue * L_EDGE
    k_fe = punch_stiffness_fe(width, residue, metal=0.0)
    assert 0.9 * k_layer < k_fe < k_layer     # the free edges relieve the confinement a little
