/* CablePlant equations for the shared framework; specification: CablePlant.mo (same names, same order).
 *
 *   s      = x - gap                                       nominal blade depth (argument of the unevenness)
 *   kappa  = stiffness_scale * (1 + a n(s)),  n(s) = (1/3) sum_k sin(2 pi s / lambda_k + seed k golden_angle)
 *   e      = x - gap - cut_depth                           rigid-cable indentation below the cut surface
 *   r      = insulation_thickness - cut_depth              residue (insulation left under the blade)
 *   c_b    = span^3 / (3 EI)                               cantilever compliance, in series with the contact
 *   k_r    = k_ins T / max(r, R_FLOOR)                     the remaining layer (Winkler: E A / r, k_ins = E A / T)
 *   f_el   = 0                                                          e <= 0      (gap)
 *          = kappa k_r e / (1 + kappa k_r c_b)                          e <= e_c    (insulation)
 *          = kappa (k_r r + k_cond (e - r)) / (1 + kappa k_cond c_b)    e >  e_c    (conductor)
 *            with e_c = r (1 + kappa k_r c_b): the blade net of bending reaches the conductor
 *   f      = max(f_el + d_layer v, 0) in contact
 *   d(cut_depth)/dt       = (f - F_cut)/c_cut  while cutting, f > F_cut and cut_depth < insulation_thickness
 *   d(stripped_length)/dt = rotation_speed * pitch  while residue < residue_tolerance
 *   conductor_damage      = max(peak hold at substep ends, current penetration)
 */
#include <math.h>
#include "fmu_framework.h"

#define PI 3.14159265358979323846
#define GOLDEN_ANGLE 2.39996322972865332   /* pi (3 - sqrt 5) [rad] */
#define GOLDEN_RATIO 1.618033988749895
#define GOLDEN_RATIO_SQ 2.618033988749895
#define K_BEND_RIGID 1e30                  /* reported k_bend for span = 0 */
#define R_FLOOR 1e-6                       /* [m] residue below which the layer stiffness stops growing */

/* Everything the contact law gives for one state (cut_depth) at the held inputs. */
typedef struct {
    double unevenness, kappa, residue, k_layer, e, e_c, f_el, f, contact_stiffness, bending_deflection, depth,
        penetration;
    int layer;
} Contact;

/* span^3 / (3 EI), through the calculated parameter k_bend (set at initialization) */
static double compliance_bend(const ModelVariables *v) { return v->span > 0.0 ? 1.0 / v->k_bend : 0.0; }

static double unevenness_shape(const ModelVariables *v, double s) {
    const double lambda = v->unevenness_wavelength, phi = (double)v->seed * GOLDEN_ANGLE;
    return (sin(2.0 * PI * s / lambda + phi) + sin(2.0 * PI * s / (lambda / GOLDEN_RATIO) + 2.0 * phi) +
            sin(2.0 * PI * s / (lambda / GOLDEN_RATIO_SQ) + 3.0 * phi)) / 3.0;
}

/* The stiffness multiplier 1 + a n(x - gap): a function of the held input x only. */
static double unevenness_at(const ModelVariables *v) {
    return 1.0 + v->unevenness_amplitude * unevenness_shape(v, v->x - v->gap);
}

/* The contact for one state (cut_depth), with the unevenness of the held blade position. */
static Contact contact(const ModelVariables *v, double cut_depth, double unevenness) {
    Contact c;
    const double cb = compliance_bend(v);
    c.unevenness = unevenness;
    c.kappa = v->stiffness_scale * c.unevenness;
    c.residue = v->insulation_thickness - cut_depth;
    /* a thinner remaining layer is stiffer: k_insulation is the stiffness of the full, uncut layer */
    c.k_layer = v->k_insulation * v->insulation_thickness / fmax(c.residue, R_FLOOR);
    c.e = v->x - v->gap - cut_depth;
    c.e_c = c.residue * (1.0 + c.kappa * c.k_layer * cb);
    if (c.e <= 0.0) {
        c.layer = 0;
        c.f_el = 0.0;
        c.contact_stiffness = 0.0;
        c.f = 0.0;
    } else if (c.e <= c.e_c) {
        c.layer = 1;
        c.f_el = c.kappa * c.k_layer * c.e / (1.0 + c.kappa * c.k_layer * cb);
        c.contact_stiffness = c.kappa * c.k_layer / (1.0 + c.kappa * c.k_layer * cb);
        c.f = fmax(c.f_el + v->d_insulation * v->v, 0.0);
    } else {
        c.layer = 2;
        c.f_el = c.kappa * (c.k_layer * c.residue + v->k_conductor * (c.e - c.residue)) /
                 (1.0 + c.kappa * v->k_conductor * cb);
        c.contact_stiffness = c.kappa * v->k_conductor / (1.0 + c.kappa * v->k_conductor * cb);
        c.f = fmax(c.f_el + v->d_conductor * v->v, 0.0);
    }
    c.bending_deflection = cb * c.f_el;
    c.depth = fmax(v->x - v->gap - c.bending_deflection, 0.0);
    c.penetration = fmax(v->x - v->gap - c.bending_deflection - v->insulation_thickness, 0.0);
    return c;
}

fmi2Status model_check_parameters(ModelInstance *m) {
    const ModelVariables *v = &m->v;
    /* the table already checks signs and ranges; repeated here where a value is physically invalid */
    if (!(v->insulation_thickness > 0.0)) return fw_invalid(m, "insulation_thickness", v->insulation_thickness, "must be > 0");
    if (!(v->k_insulation > 0.0)) return fw_invalid(m, "k_insulation", v->k_insulation, "must be > 0");
    if (!(v->k_conductor > 0.0)) return fw_invalid(m, "k_conductor", v->k_conductor, "must be > 0");
    if (!(v->stiffness_scale > 0.0)) return fw_invalid(m, "stiffness_scale", v->stiffness_scale, "must be > 0");
    if (v->d_insulation < 0.0) return fw_invalid(m, "d_insulation", v->d_insulation, "must be >= 0");
    if (v->d_conductor < 0.0) return fw_invalid(m, "d_conductor", v->d_conductor, "must be >= 0");
    if (v->span < 0.0 || v->span > 0.2) return fw_invalid(m, "span", v->span, "must lie in [0, 0.2] m");
    if (v->gap < 0.0) return fw_invalid(m, "gap", v->gap, "must be >= 0");
    if (!(v->unevenness_amplitude >= 0.0 && v->unevenness_amplitude < 1.0))
        return fw_invalid(m, "unevenness_amplitude", v->unevenness_amplitude, "must lie in [0, 1) so that the stiffness stays > 0");
    if (!(v->unevenness_wavelength > 0.0)) return fw_invalid(m, "unevenness_wavelength", v->unevenness_wavelength, "must be > 0");
    if (v->cutting_resistance < 0.0) return fw_invalid(m, "cutting_resistance", v->cutting_resistance, "must be >= 0");
    if (!(v->c_cut > 0.0)) return fw_invalid(m, "c_cut", v->c_cut, "must be > 0");
    if (v->rotation_speed < 0.0) return fw_invalid(m, "rotation_speed", v->rotation_speed, "must be >= 0");
    if (v->pitch < 0.0) return fw_invalid(m, "pitch", v->pitch, "must be >= 0");
    if (!(v->steel_core_diameter < v->conductor_diameter))
        return fw_invalid(m, "steel_core_diameter", v->steel_core_diameter, "must be smaller than conductor_diameter");
    if (!(v->steel_strand_diameter <= v->steel_core_diameter))
        return fw_invalid(m, "steel_strand_diameter", v->steel_strand_diameter, "must not exceed steel_core_diameter");
    return fmi2OK;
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
    v->EI = bending_stiffness(v);
    v->k_bend = v->span > 0.0 ? 3.0 * v->EI / pow(v->span, 3) : K_BEND_RIGID;
    v->cut_depth = 0.0;
    v->stripped_length = 0.0;
    v->damage_hold = 0.0;
}

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    const ModelVariables *v = &m->v;
    const double cut_depth = x[STATE_cut_depth];
    const Contact c = contact(v, cut_depth, v->unevenness);  /* set by model_begin_step */
    (void)t;
    dx[STATE_cut_depth] = (v->cutting && cut_depth < v->insulation_thickness && c.f > v->cutting_resistance)
                              ? (c.f - v->cutting_resistance) / v->c_cut : 0.0;
    dx[STATE_stripped_length] = c.residue < v->residue_tolerance ? v->rotation_speed * v->pitch : 0.0;
}

void model_begin_step(ModelInstance *m) { m->v.unevenness = unevenness_at(&m->v); }

void model_after_substep(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    (void)t;
    /* the conductor is not cut: a substep that crosses the cap ends on it */
    if (v->cut_depth > v->insulation_thickness) v->cut_depth = v->insulation_thickness;
    v->damage_hold = fmax(v->damage_hold, contact(v, v->cut_depth, v->unevenness).penetration);
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    const Contact c = contact(v, v->cut_depth, unevenness_at(v));  /* x may have been set since the step */
    (void)t;
    v->f = c.f;
    v->depth = c.depth;
    v->layer = c.layer;
    v->residue = c.residue;
    v->contact_stiffness = c.contact_stiffness;
    v->bending_deflection = c.bending_deflection;
    v->unevenness = c.unevenness;
    v->conductor_damage = fmax(v->damage_hold, c.penetration);
}
