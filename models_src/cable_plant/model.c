/* CablePlant equations for the shared framework; specification: CablePlant.mo (same names, same order).
 *
 * A wedge blade (edge length L, tip radius rho, included angle 2 beta) on an XLPE layer over a stranded
 * aluminium conductor; the cable bends in series. Rate-independent (no rate law has a source):
 *
 *   kappa  = stiffness_scale (1 + a n(x - gap))           scales the insulation's E, flow stress and G_c
 *   w0     = 2 rho cos(beta)                               contact width of the rounded tip
 *   H      = (2 + pi) sigma_y / sqrt(3)                    Prandtl plane-strain punch flow pressure
 *   history (sampled at substep ends): cut_depth c, plastic_depth p (the wedge's dent below the cut),
 *                                     conductor_damage d (the strands' permanent dent)
 *   r      = max(T - c - p, 0)                             residue under the blade
 *   w      = w0 + 2 p tan(beta)                            contact width in the insulation
 *   w_c    = w + r + 2 d tan(beta)                         width at the conductor (2:1 spread, dent)
 *   C(h, w, E, nu) = ln(1 + a rho + b rho^2) / (pi E' L), rho = h / w, E' = E / (1 - nu^2),
 *            a = pi E' / M (thin bonded layer, M the constrained modulus), b = exp(2 c(nu)) (thick layer)
 *   C      = C(r, w, kappa E_ins, nu_ins) + C(d_al, w_c, E_al, nu_al) + span^3 / (3 EI)   in series
 *   e      = x - gap - c - p - d;  f_trial = e / C (0 for e <= 0)
 *   limits : insulation flow kappa H_ins L w (hardening 2 kappa H_ins L tan(beta)) while r > 0,
 *            cut F_cut = kappa L (G_c + H_ins w0) (Atkins: fracture + tip ploughing) while cutting and r > 0,
 *            conductor flow H_al L w_c (hardening 2 H_al L tan(beta))
 *   f      = min(f_trial, lowest limit); the excess e - limit C goes into the yielding element:
 *            dc = excess (cut),  dp or dd = excess / (1 + h C) (linear hardening, C frozen)
 *   d(stripped_length)/dt = rotation_speed pitch  while r <= residue_tolerance
 * Outputs show the history as if committed at the present input ("pending" increments), so a
 * communication point reads the same force the next substep commits.
 */
#include <math.h>
#include "fmu_framework.h"

#define PI 3.14159265358979323846
#define GOLDEN_ANGLE 2.39996322972865332   /* pi (3 - sqrt 5) [rad] */
#define GOLDEN_RATIO 1.618033988749895
#define GOLDEN_RATIO_SQ 2.618033988749895
#define K_BEND_RIGID 1e30                  /* reported k_bend for span = 0 */
#define NO_LIMIT 1e300                     /* [N] an element that cannot yield any more */
#define RESIDUE_THROUGH 1e-12              /* [m] a residue below a picometre is cut through (rounding) */
#define ON_LIMIT 1e-9                      /* relative: a force this close to a limit is on it (loading) */

enum { YIELD_NONE = 0, YIELD_INSULATION = 1, YIELD_CUT = 2, YIELD_CONDUCTOR = 3 };

/* Everything the contact law gives for the held input x and one history (c, p, d). */
typedef struct {
    double unevenness, kappa, residue, width, width_conductor, f_trial, limit, hardening, f, contact_stiffness,
        bending_deflection, depth, pressure;
    double cut_depth, plastic_depth, conductor_damage; /* the history with the pending increment applied */
    int layer, yielding;
} Contact;

/* Thick-layer constant of a flat punch on a layer bonded to a rigid base, as a function of Poisson's
 * ratio: quadratic fit (within 0.01 for nu 0.2-0.49) to the plane-strain finite-element solution of
 * tests/test_cable_contact.py at r/w 50-150, where the compliance is (2/(pi E'))(ln(r/w) + c). */
static double thick_layer_constant(double nu) { return 0.78962 + 1.72943 * nu - 4.93533 * nu * nu; }

/* Elastic compliance [m/N] of a layer of thickness h bonded to a rigid base under a flat contact of
 * width w and length L (plane strain): exact in the thin limit (Winkler modulus M/h, Johnson 1985
 * sec. 5.9) and in the thick limit (the 2D punch's logarithm), within 10 % of FE between. */
static double layer_compliance(double h, double w, double modulus, double nu, double length) {
    if (h <= 0.0) return 0.0;
    const double e_plane = modulus / (1.0 - nu * nu);
    const double m_constrained = modulus * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    const double rho = h / w, c = thick_layer_constant(nu);
    return log(1.0 + PI * e_plane / m_constrained * rho + exp(2.0 * c) * rho * rho) / (PI * e_plane * length);
}

/* span^3 / (3 EI), through the calculated parameter k_bend (set at initialization) */
static double compliance_bend(const ModelVariables *v) { return v->span > 0.0 ? 1.0 / v->k_bend : 0.0; }

static double unevenness_shape(const ModelVariables *v, double s) {
    const double lambda = v->unevenness_wavelength, phi = (double)v->seed * GOLDEN_ANGLE;
    return (sin(2.0 * PI * s / lambda + phi) + sin(2.0 * PI * s / (lambda / GOLDEN_RATIO) + 2.0 * phi) +
            sin(2.0 * PI * s / (lambda / GOLDEN_RATIO_SQ) + 3.0 * phi)) / 3.0;
}

/* The material multiplier 1 + a n(x - gap): a function of the held input x only. */
static double unevenness_at(const ModelVariables *v) {
    return 1.0 + v->unevenness_amplitude * unevenness_shape(v, v->x - v->gap);
}

/* The contact at the held x for the committed history in v, with the unevenness given. */
/* Residue under the blade for a cut c and a dent p; 0 once cut through. */
static double residue_of(const ModelVariables *v, double cut_depth, double plastic_depth) {
    const double r = v->insulation_thickness - cut_depth - plastic_depth;
    return r > RESIDUE_THROUGH ? r : 0.0;
}

static Contact contact(const ModelVariables *v, double unevenness) {
    Contact c;
    const double tan_beta = tan(v->blade_wedge_angle / 2.0), length = v->blade_edge_length;
    const double cb = compliance_bend(v);
    double limit_cut = NO_LIMIT, limit_insulation = NO_LIMIT, limit_conductor, compliance;
    c.unevenness = unevenness;
    c.kappa = v->stiffness_scale * unevenness;
    c.residue = residue_of(v, v->cut_depth_held, v->plastic_depth_held);
    c.width = v->tip_width + 2.0 * v->plastic_depth_held * tan_beta;
    c.width_conductor = c.width + c.residue + 2.0 * v->conductor_damage_held * tan_beta;
    compliance = layer_compliance(c.residue, c.width, c.kappa * v->E_insulation, v->nu_insulation, length) +
                 layer_compliance(v->aluminium_strand_diameter, c.width_conductor, v->E_aluminium, v->nu_aluminium,
                                  length) + cb;
    c.cut_depth = v->cut_depth_held;
    c.plastic_depth = v->plastic_depth_held;
    c.conductor_damage = v->conductor_damage_held;
    {
        const double e = v->x - v->gap - v->cut_depth_held - v->plastic_depth_held - v->conductor_damage_held;
        c.f_trial = e > 0.0 ? e / compliance : 0.0;
        c.layer = e > 0.0 ? 1 : 0;  /* 2 below, once the pending history is through */
    }
    {   /* the dent at which the wedge's flow force reaches the cut: beyond it only the cut runs */
        const double p_cut = v->insulation_fracture_energy / (2.0 * v->insulation_flow_pressure * tan_beta);
        if (c.residue > 0.0) {
            if (!v->cutting || v->plastic_depth_held < p_cut * (1.0 - 1e-12))  /* rounding: p_cut reached */
                limit_insulation = c.kappa * v->insulation_flow_pressure * length * c.width;
            if (v->cutting) limit_cut = c.kappa * length * (v->insulation_fracture_energy + v->insulation_flow_pressure * v->tip_width);
        }
        limit_conductor = v->conductor_flow_pressure * length * c.width_conductor;
        /* the lowest limit yields; on a tie the cut before the dent before the conductor */
        c.yielding = YIELD_CONDUCTOR;
        c.limit = limit_conductor;
        c.hardening = 2.0 * v->conductor_flow_pressure * length * tan_beta;
        if (limit_insulation < c.limit) {
            c.yielding = YIELD_INSULATION;
            c.limit = limit_insulation;
            c.hardening = 2.0 * c.kappa * v->insulation_flow_pressure * length * tan_beta;
        }
        if (limit_cut <= c.limit) {
            c.yielding = YIELD_CUT;
            c.limit = limit_cut;
            c.hardening = 0.0;
        }
        if (c.f_trial >= c.limit * (1.0 - ON_LIMIT)) {
            /* the excess approach the yielding element takes (C frozen); with hardening h its flow
             * force rises by h times its share: the force is limit + h dp, the elastic force left */
            const double excess = fmax(c.f_trial - c.limit, 0.0) * compliance;
            double taken = excess;  /* what the yielding element takes of it */
            if (c.yielding == YIELD_INSULATION) {
                const double room = fmin(p_cut - v->plastic_depth_held, v->insulation_thickness - v->cut_depth_held - v->plastic_depth_held);
                taken = fmin(excess / (1.0 + c.hardening * compliance), v->cutting ? room : v->insulation_thickness - v->cut_depth_held - v->plastic_depth_held);
                c.plastic_depth = v->plastic_depth_held + taken;
            } else if (c.yielding == YIELD_CUT) {
                taken = fmin(excess, v->insulation_thickness - v->plastic_depth_held - v->cut_depth_held);
                c.cut_depth = v->cut_depth_held + taken;
            } else {
                taken = excess / (1.0 + c.hardening * compliance);
                c.conductor_damage = v->conductor_damage_held + taken;
            }
            c.f = fmin(c.f_trial, c.limit + c.hardening * taken);
            c.contact_stiffness = c.hardening > 0.0 ? 1.0 / (compliance + 1.0 / c.hardening) : 0.0;
        } else {
            c.yielding = YIELD_NONE;
            c.f = c.f_trial;
            c.contact_stiffness = c.layer > 0 ? 1.0 / compliance : 0.0;
        }
    }
    c.residue = residue_of(v, c.cut_depth, c.plastic_depth);
    if (c.layer > 0 && c.residue <= 0.0) c.layer = 2;
    c.pressure = c.f / (length * (c.residue > 0.0 ? c.width : c.width_conductor));
    c.bending_deflection = cb * c.f;
    c.depth = fmax(v->x - v->gap - c.bending_deflection, 0.0);
    return c;
}

static double bending_stiffness(const ModelVariables *v);

FwStatus model_check_parameters(ModelInstance *m) {
    const ModelVariables *v = &m->v;
    /* the table already checks signs and ranges; repeated here where a value is physically invalid */
    if (!(v->insulation_thickness > 0.0)) return fw_invalid(m, "insulation_thickness", v->insulation_thickness, "must be > 0");
    if (!(v->stiffness_scale > 0.0)) return fw_invalid(m, "stiffness_scale", v->stiffness_scale, "must be > 0");
    if (v->span < 0.0 || v->span > 0.2) return fw_invalid(m, "span", v->span, "must lie in [0, 0.2] m");
    if (v->gap < 0.0) return fw_invalid(m, "gap", v->gap, "must be >= 0");
    if (!(v->unevenness_amplitude >= 0.0 && v->unevenness_amplitude < 1.0))
        return fw_invalid(m, "unevenness_amplitude", v->unevenness_amplitude, "must lie in [0, 1) so that the stiffness stays > 0");
    if (!(v->unevenness_wavelength > 0.0)) return fw_invalid(m, "unevenness_wavelength", v->unevenness_wavelength, "must be > 0");
    /* thick_layer_constant is fitted for 0.2-0.49 (variables.toml declares that range) */
    if (!(v->nu_insulation >= 0.2 && v->nu_insulation <= 0.49))
        return fw_invalid(m, "nu_insulation", v->nu_insulation, "must lie in [0.2, 0.49], the thick-layer fit's range");
    if (!(v->nu_aluminium >= 0.2 && v->nu_aluminium <= 0.49))
        return fw_invalid(m, "nu_aluminium", v->nu_aluminium, "must lie in [0.2, 0.49], the thick-layer fit's range");
    if (!(v->blade_wedge_angle > 0.0 && v->blade_wedge_angle < PI))
        return fw_invalid(m, "blade_wedge_angle", v->blade_wedge_angle, "must lie in (0, pi) rad");
    if (!(v->blade_tip_radius > 0.0)) return fw_invalid(m, "blade_tip_radius", v->blade_tip_radius, "must be > 0");
    if (!(v->blade_edge_length > 0.0)) return fw_invalid(m, "blade_edge_length", v->blade_edge_length, "must be > 0");
    if (v->rotation_speed < 0.0) return fw_invalid(m, "rotation_speed", v->rotation_speed, "must be >= 0");
    if (v->pitch < 0.0) return fw_invalid(m, "pitch", v->pitch, "must be >= 0");
    if (!(v->steel_core_diameter < v->conductor_diameter))
        return fw_invalid(m, "steel_core_diameter", v->steel_core_diameter, "must be smaller than conductor_diameter");
    if (!(v->steel_strand_diameter <= v->steel_core_diameter))
        return fw_invalid(m, "steel_strand_diameter", v->steel_strand_diameter, "must not exceed steel_core_diameter");
    if (!isfinite(bending_stiffness(v))) {  /* fourth powers of diameters beyond ~1e77 m overflow */
        fw_log(m, FW_ERROR, "invalid values: the cable's bending stiffness EI = %g N.m2 is not finite (diameters: "
               "conductor_diameter %g m, insulation_thickness %g m, strands %g m and %g m; moduli up to %g Pa)",
               bending_stiffness(v), v->conductor_diameter, v->insulation_thickness, v->steel_strand_diameter,
               v->aluminium_strand_diameter, fmax(v->E_steel, fmax(v->E_aluminium, v->E_insulation)));
        return FW_ERROR;
    }
    return FW_OK;
}

/* Paper Eq. 9, EI = sum E_i I_i about the cable axis. A ring of n strands of area A at radius r
 * contributes n (I_own + A r^2 / 2) (parallel-axis term averaged over the ring, n >= 3); steel 1 + 6
 * strands at r = d_steel; aluminium 9 + 15 strands on radii core/2 + d_al/2 and one d_al further out;
 * insulation an annulus of insulation_thickness around the conductor diameter. */
static double bending_stiffness(const ModelVariables *v) {
    const double ds = v->steel_strand_diameter, da = v->aluminium_strand_diameter;
    const double a_st = PI * ds * ds / 4.0, i_st = PI * pow(ds, 4) / 64.0;
    const double a_al = PI * da * da / 4.0, i_al = PI * pow(da, 4) / 64.0;
    const double r_al1 = v->steel_core_diameter / 2.0 + da / 2.0, r_al2 = r_al1 + da;
    const double i_steel = 7.0 * i_st + 6.0 * a_st * ds * ds / 2.0;
    const double i_aluminium = 24.0 * i_al + a_al * (9.0 * r_al1 * r_al1 + 15.0 * r_al2 * r_al2) / 2.0;
    const double i_insulation =
        PI / 64.0 * (pow(v->conductor_diameter + 2.0 * v->insulation_thickness, 4) - pow(v->conductor_diameter, 4));
    return v->E_steel * i_steel + v->E_aluminium * i_aluminium + v->E_insulation * i_insulation;
}

void model_initialize(ModelInstance *m) {
    ModelVariables *v = &m->v;
    const double length = v->blade_edge_length;
    v->EI = bending_stiffness(v);
    v->k_bend = v->span > 0.0 ? 3.0 * v->EI / pow(v->span, 3) : K_BEND_RIGID;
    v->tip_width = 2.0 * v->blade_tip_radius * cos(v->blade_wedge_angle / 2.0);
    v->insulation_flow_pressure = (2.0 + PI) * v->insulation_yield_stress / sqrt(3.0);
    v->conductor_flow_pressure = (2.0 + PI) * v->aluminium_yield_stress / sqrt(3.0);
    v->cutting_resistance = length * (v->insulation_fracture_energy + v->insulation_flow_pressure * v->tip_width);
    v->k_insulation = 1.0 / layer_compliance(v->insulation_thickness, v->tip_width, v->E_insulation, v->nu_insulation, length);
    v->k_conductor = 1.0 / layer_compliance(v->aluminium_strand_diameter, v->tip_width, v->E_aluminium, v->nu_aluminium, length);
    v->cut_depth_held = 0.0;
    v->plastic_depth_held = 0.0;
    v->conductor_damage_held = 0.0;
    v->stripped_length = 0.0;
}

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    const ModelVariables *v = &m->v;
    const Contact c = contact(v, v->unevenness);  /* set by model_begin_step */
    (void)t;
    (void)x;
    dx[STATE_stripped_length] = c.residue <= v->residue_tolerance ? v->rotation_speed * v->pitch : 0.0;
}

void model_begin_step(ModelInstance *m) { m->v.unevenness = unevenness_at(&m->v); }

void model_after_substep(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    const Contact c = contact(v, v->unevenness);
    (void)t;
    /* commit the history: the cut, the dent and the conductor's damage never recede */
    v->cut_depth_held = c.cut_depth;
    v->plastic_depth_held = c.plastic_depth;
    v->conductor_damage_held = c.conductor_damage;
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    const Contact c = contact(v, unevenness_at(v));  /* x may have been set since the step */
    (void)t;
    v->f = c.f;
    v->depth = c.depth;
    v->layer = c.layer;
    v->residue = c.residue;
    v->contact_stiffness = c.contact_stiffness;
    v->bending_deflection = c.bending_deflection;
    v->contact_pressure = c.pressure;
    v->contact_width = c.residue > 0.0 ? c.width : c.width_conductor;
    v->cut_depth = c.cut_depth;
    v->plastic_depth = c.plastic_depth;
    v->conductor_damage = c.conductor_damage;
    v->unevenness = c.unevenness;
}
