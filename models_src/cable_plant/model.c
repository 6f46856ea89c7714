/* CablePlant equations for the shared framework; specification: CablePlant.mo (same names, same order).
 *
 * The rotary stripper's cross-section: an insulation ring of outer radius R = D/2 + T around the
 * stripper's axis, the conductor's crowns' circle (radius Rc = D/2) offset by the eccentricity e at the
 * angle psi, n_s round outer strands (radius r_s, crowns on that circle, laid at the angle lambda). A
 * straight wedge edge (tip radius rho, included angle 2 beta, length L, tilted gamma out of the
 * section) lies at the distance Re = R - delta from the axis, its middle at the head's angle theta:
 *
 *   delta  = x - gap - bending,  bending = C_b f  (the cable in series: f = F(x - gap - C_b f), Newton)
 *   t(phi) = R - e cos(phi - psi) - sqrt(Rc^2 - e^2 sin^2(phi - psi))   local thickness to the crowns
 *   per angle bin i (history: cut c_i, dent p_i, at the bin's evaluation point on the edge):
 *     the edge over the bin: lateral s in [Re tan(lo), Re tan(hi)] clipped to the chord and the blade,
 *     l_i = that length / cos(gamma); its depth at the middle s_m: d_i = R - sqrt(Re^2 + s_m^2)
 *     e_i = d_i - c_i - p_i (approach);  r_i = t_i + valley_i - c_i - p_i (insulation to the metal)
 *     per unit length: C'_i = C(r_i, w_i, kappa E_ins) + C(d_al, w_i + r_i, E_al)   (the layer law)
 *     limits: dent kappa H (w_i + 2 mu p_i), w_i = w0 + 2 p_i tan(beta)   (hardening 2 kappa H (tan b + mu))
 *             cut  kappa (G_c + H w0 + 2 mu H p_i)                       (while cutting)
 *     f_i = l_i min(e_i / C'_i, limit + h taken), the excess to the yielding element as before
 *   per outer strand k: crown top along the edge's normal h_k = (c + (Rc - r_s) u(phi_k)) . n + r_s,
 *     q_k = h_k - Re;  elastic approach q_k - D_k;  compliance C_k = sqrt(pi)(1 - nu^2) / (2 E sqrt(A_k));
 *     flow at H_al A(D): A(D) the area the round-tipped wedge projects into the crown (curvature
 *     rho_c = r_s / cos^2(lambda - gamma) along the edge) at dent D; yielding: q - D = C(D) H A(D)
 *   F = sum f_i + sum f_k
 * Outputs show the history as if committed at the present input ("pending" increments), so a
 * communication point reads the same force the next substep commits.
 */
#include <math.h>
#include "fmu_framework.h"

#define PI 3.14159265358979323846
#define TWO_PI 6.28318530717958647692
#define GOLDEN_ANGLE 2.39996322972865332   /* pi (3 - sqrt 5) [rad] */
#define GOLDEN_RATIO 1.618033988749895
#define GOLDEN_RATIO_SQ 2.618033988749895
#define K_BEND_RIGID 1e30                  /* reported k_bend for span = 0 */
#define NO_LIMIT 1e300                     /* [N/m] an element that cannot yield any more */
#define RESIDUE_THROUGH 1e-12              /* [m] a residue below a picometre is cut through (rounding) */
#define ON_LIMIT 1e-9                      /* relative: a force this close to a limit is on it (loading) */
#define MAX_BINS 720                       /* variables.toml: the storage arrays' length, ring_bins' max */
#define MAX_STRANDS 40                     /* variables.toml: outer_strand_count's max */
#define CROWN_NODES 48                     /* midpoint rule of the crown's contact area (README: < 0.1 %) */
#define NEWTON_ITERATIONS 60               /* the bending and the crown solves: both converge in < 10 */
#define MIN_PITCH 2e-4                     /* [m/rev] a helix must clear the ~0.1 mm kerf of its last pass */
/* the hot loops' minimum and maximum of finite values (libm's fmin and fmax are calls) */
#define LESSER(a, b) ((a) < (b) ? (a) : (b))
#define GREATER(a, b) ((a) > (b) ? (a) : (b))

/* The load of the edge at one depth: every element with its pending yield. */
typedef struct {
    double force, stiffness;           /* [N], [N/m] the tangent d force / d depth (no bending) */
    double engaged, insulation_force;  /* [m] edge length pressing the insulation, [N] its force */
    double strand_force, strand_area;  /* [N], [m2] of the loaded crowns (pressure: the highest) */
    double strand_pressure;            /* [Pa] the highest crown pressure */
    double worst_dent;                 /* [m] the worst strand's dent, pending */
    int worst_strand;                  /* -1 none dented */
} Load;

/* The geometry of the edge for one depth delta and the head's angle: what every element needs. */
typedef struct {
    double re, cos_t, sin_t;            /* [m] edge line's distance from the axis; cos, sin of theta */
    double tan_clip;                     /* the edge's lateral half-extent / re: the chord or the blade */
    double kappa;                        /* the material multiplier */
    double crown_offset;                 /* [rad] the crowns' rotation with the axial position (lay) */
    double tan_half_bin, per_cos_tilt, p_cut, tan_beta;
    double cos_offset, sin_offset;       /* the crowns' turn with the lay */
    int first, count;                    /* the bins to visit: first, first + 1, ... (mod n) */
} Edge;

/* ---- the layer law (unchanged): compliance per unit length of a bonded layer under a flat contact */

/* Thick-layer constant of a flat punch on a layer bonded to a rigid base, as a function of Poisson's
 * ratio: quadratic fit (within 0.01 for nu 0.2-0.49) to the plane-strain finite-element solution of
 * tests/test_cable_contact.py at r/w 50-150, where the compliance is (2/(pi E'))(ln(r/w) + c). */
static double thick_layer_constant(double nu) { return 0.78962 + 1.72943 * nu - 4.93533 * nu * nu; }

/* Elastic compliance per unit length [m2/N] of a layer of thickness h bonded to a rigid base under a
 * flat contact of width w (plane strain): exact in the thin limit (Winkler modulus M/h, Johnson 1985
 * sec. 5.9) and in the thick limit (the 2D punch's logarithm), within 10 % of FE between. */
static double layer_compliance(double h, double w, double modulus, double nu) {
    if (h <= 0.0) return 0.0;
    const double e_plane = modulus / (1.0 - nu * nu);
    const double m_constrained = modulus * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    const double rho = h / w, c = thick_layer_constant(nu);
    return log(1.0 + PI * e_plane / m_constrained * rho + exp(2.0 * c) * rho * rho) / (PI * e_plane);
}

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

/* ---- geometry */

static double outer_radius(const ModelVariables *v) { return v->conductor_diameter / 2.0 + v->insulation_thickness; }
static double tan_beta(const ModelVariables *v) { return tan(v->blade_wedge_angle / 2.0); }
static double bin_width(const ModelVariables *v) { return TWO_PI / (double)v->ring_bins; }

/* t(phi): the insulation's local thickness to the crowns' circle along the ray at phi. */
static double local_thickness(const ModelVariables *v, double phi) {
    const double rc = v->conductor_diameter / 2.0, e = v->eccentricity, d = phi - v->eccentricity_angle;
    const double sd = sin(d);
    return outer_radius(v) - e * cos(d) - sqrt(rc * rc - e * e * sd * sd);
}

/* [rad] the crowns' rotation at the head's axial position z = pitch theta / 2 pi: a strand at the
 * radius Rc - r_s turns tan(lambda) / (Rc - r_s) per metre of axis. */
static double crown_rotation(const ModelVariables *v) {
    const double z = v->pitch * v->blade_angle / TWO_PI;
    return z * tan(v->lay_angle) / (v->conductor_diameter / 2.0 - v->aluminium_strand_diameter / 2.0);
}

/* The crown's radius of curvature along the edge: the strand's section in the edge's plane is an
 * ellipse of semi-axes r_s and r_s / cos(lambda - gamma). */
static double crown_curvature(const ModelVariables *v) {
    const double c = cos(v->lay_angle - v->edge_tilt);
    return v->aluminium_strand_diameter / 2.0 / (c * c);
}

/* [m] how far below the crowns' circle the metal lies at bin i: the nearest crown's profile s^2 / 2 rho_c
 * at the tangential distance s from it, the interstice filled with insulation to one strand radius
 * (judgement). */
static double valley_depth(const ModelVariables *v, int i, double crown_offset) {
    const double rc = v->conductor_diameter / 2.0, pitch_angle = TWO_PI / (double)v->outer_strand_count;
    double offset = v->bin_crown_angle[i] - crown_offset;
    offset -= pitch_angle * floor(offset / pitch_angle + 0.5);
    {
        const double s = rc * offset, depth = s * s / (2.0 * crown_curvature(v));
        return fmin(depth, v->aluminium_strand_diameter / 2.0);
    }
}

/* ---- the crown: the area a round-tipped wedge projects into a strand's crown at the dent D */

/* Width [m] of the wedge's contact at the local penetration h: the tip's circle up to where the flanks
 * begin, h_t = rho (1 - sin beta), the flanks beyond. */
static double wedge_width(const ModelVariables *v, double h, double *slope) {
    const double rho = v->blade_tip_radius, sb = sin(v->blade_wedge_angle / 2.0);
    const double h_t = rho * (1.0 - sb);
    if (h <= 0.0) {
        *slope = 0.0;
        return 0.0;
    }
    if (h < h_t) {
        const double root = sqrt(2.0 * rho * h - h * h);
        *slope = (rho - h) / root;
        return 2.0 * root;
    }
    *slope = 2.0 * tan_beta(v);
    return v->tip_width + 2.0 * (h - h_t) * tan_beta(v);
}

/* A(D) = 2 a int_0^{pi/2} w(D cos^2 u) cos u du, a = sqrt(2 rho_c D) (the crown's depth profile
 * D - s^2 / (2 rho_c) along the edge, s = a sin u), by the midpoint rule; its derivative dA/dD. */
/* cos u at the midpoint rule's nodes: the same for every instance, computed once */
static double crown_nodes[CROWN_NODES];
static int crown_nodes_ready;

static void prepare_crown_nodes(void) {
    int j;
    if (crown_nodes_ready) return;
    for (j = 0; j < CROWN_NODES; j++) crown_nodes[j] = cos(((double)j + 0.5) * (PI / 2.0 / CROWN_NODES));
    crown_nodes_ready = 1;
}

static double crown_area(const ModelVariables *v, double dent, double *derivative) {
    double sum = 0.0, sum_slope = 0.0;
    const double a = sqrt(2.0 * crown_curvature(v) * dent), du = PI / 2.0 / CROWN_NODES;
    int j;
    if (dent <= 0.0) {
        *derivative = 0.0;
        return 0.0;
    }
    for (j = 0; j < CROWN_NODES; j++) {
        const double cu = crown_nodes[j];
        double slope;
        sum += wedge_width(v, dent * cu * cu, &slope) * cu;
        sum_slope += slope * cu * cu * cu;
    }
    {
        const double area = 2.0 * a * sum * du;
        *derivative = area / (2.0 * dent) + 2.0 * a * sum_slope * du;
        return area;
    }
}

/* Boussinesq's flat punch of the contact's area (Johnson 1985 sec. 3.8), the tip's own square w0^2
 * the least (judgement: an undented crown still bears on the tip's width). */
static double crown_compliance_of_area(const ModelVariables *v, double area) {
    const double least = v->tip_width * v->tip_width;
    return sqrt(PI) * (1.0 - v->nu_aluminium * v->nu_aluminium) / (2.0 * v->E_aluminium * sqrt(fmax(area, least)));
}

/* The dent D' >= D at which a crown pressed to the penetration q flows: q - D' = C(D') H A(D'), by
 * Newton from the elastic side, kept in [D, q]. */
static double crown_yield_dent(const ModelVariables *v, double q, double dent) {
    double lo = dent, hi = q, d = dent;
    int k;
    for (k = 0; k < NEWTON_ITERATIONS; k++) {
        double da;
        const double area = crown_area(v, d, &da);
        const double c = crown_compliance_of_area(v, area);
        const double g = q - d - c * v->conductor_flow_pressure * area;   /* decreasing in d */
        /* d/dd [C(A) A] = d/dd [k sqrt(max(A, A0)) ...]: C A = k A / sqrt(max(A, A0)) */
        const double least = v->tip_width * v->tip_width;
        const double dca = area > least ? 0.5 * c * da : c * da;
        const double dg = -1.0 - v->conductor_flow_pressure * dca;
        double next;
        if (g > 0.0) lo = d; else hi = d;
        next = d - g / dg;
        if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
        if (fabs(next - d) <= 1e-17) {
            d = next;
            break;
        }
        d = next;
    }
    return d;
}

/* ---- the edge's load at one depth */

static Edge edge_at(const ModelVariables *v, double delta, double kappa) {
    Edge g;
    const double r_out = outer_radius(v), width = bin_width(v);
    const int n = v->ring_bins;
    g.re = r_out - delta;
    g.cos_t = cos(v->blade_angle);
    g.sin_t = sin(v->blade_angle);
    g.kappa = kappa;
    g.crown_offset = v->pitch > 0.0 ? crown_rotation(v) : 0.0;
    g.cos_offset = v->pitch > 0.0 ? cos(g.crown_offset) : 1.0;
    g.sin_offset = v->pitch > 0.0 ? sin(g.crown_offset) : 0.0;
    g.first = 0;
    g.count = 0;
    g.tan_clip = 0.0;
    g.tan_half_bin = tan(0.5 * width);
    g.per_cos_tilt = 1.0 / cos(v->edge_tilt);
    g.tan_beta = tan_beta(v);
    g.p_cut = v->insulation_fracture_energy / (2.0 * v->insulation_flow_pressure * g.tan_beta);
    if (delta > 0.0) {
        const double half_chord = sqrt(fmax(r_out * r_out - g.re * g.re, 0.0));
        const double half_blade = 0.5 * v->blade_edge_length * cos(v->edge_tilt);
        const double lateral = fmin(half_chord, half_blade);
        const double reach = atan2(lateral, g.re);   /* the angle the engaged edge spans each side */
        double start = v->blade_angle - reach;
        int last;
        g.tan_clip = lateral / g.re;
        start -= TWO_PI * floor(start / TWO_PI);
        g.first = (int)floor(start / width);
        last = (int)floor((start + 2.0 * reach) / width);
        g.count = last - g.first + 1;
        if (g.count > n) g.count = n;
        if (g.first >= n) g.first -= n;
    }
    return g;
}

/* A bin's elastic compliances per unit length [m2/N] at the residue to the metal and the dent: the
 * insulation's at unit material multiplier (it scales as 1 / kappa) and the strands' under the residue's
 * 2:1 spread. */
static void bin_compliances(const ModelVariables *v, double residue, double dent, double tan_b, double *insulation,
                            double *metal) {
    const double width = v->tip_width + 2.0 * dent * tan_b;
    *insulation = layer_compliance(residue, width, v->E_insulation, v->nu_insulation);
    *metal = layer_compliance(v->aluminium_strand_diameter, width + residue, v->E_aluminium, v->nu_aluminium);
}

/* The pending history and the load of bin i (insulation only); returns the bin's force [N]. */
static double bin_load(const ModelVariables *v, const Edge *g, int i, double *stiffness, double *engaged,
                       double *cut_out, double *dent_out) {
    const double tb = g->tan_beta, mu = v->flank_friction, h_ins = v->insulation_flow_pressure, kappa = g->kappa;
    const double cut = v->bin_cut[i], dent = v->bin_dent[i], th = g->tan_half_bin;
    /* the bin's angular offset d from the edge's middle; the bin spans d -+ half a bin, clipped to the
     * chord and the blade (|d| + half a bin stays below 70 deg: the tangents are finite) */
    const double cos_d = v->bin_cos[i] * g->cos_t + v->bin_sin[i] * g->sin_t;
    const double sin_d = v->bin_sin[i] * g->cos_t - v->bin_cos[i] * g->sin_t;
    double tan_d, tan_lo, tan_hi;
    *cut_out = cut;
    *dent_out = dent;
    *stiffness = 0.0;
    *engaged = 0.0;
    if (cos_d <= 0.0) return 0.0;
    tan_d = sin_d / cos_d;
    tan_lo = GREATER((tan_d - th) / (1.0 + tan_d * th), -g->tan_clip);
    tan_hi = LESSER((tan_d + th) / (1.0 - tan_d * th), g->tan_clip);
    if (!(tan_hi > tan_lo)) return 0.0;
    {
        const double s_mid = 0.5 * g->re * (tan_lo + tan_hi), groove_radius = outer_radius(v) - cut - dent;
        const double radius_sq = g->re * g->re + s_mid * s_mid;
        double radius, approach, length, room, compliance, trial, limit_dent = NO_LIMIT, limit_cut = NO_LIMIT, limit,
            hardening, force, tangent;
        int cutting_yields;
        if (radius_sq >= groove_radius * groove_radius) return 0.0;   /* the edge above the groove: no sqrt */
        radius = sqrt(radius_sq);
        approach = groove_radius - radius;
        length = g->re * (tan_hi - tan_lo) * g->per_cos_tilt;
        if (approach <= 0.0) return 0.0;
        room = (v->pitch > 0.0 ? v->bin_thickness[i] + valley_depth(v, i, g->crown_offset) : v->bin_metal_depth[i]) - cut - dent;
        if (room <= RESIDUE_THROUGH) return 0.0;   /* through to the metal: the crowns bear the edge */
        if (v->pitch > 0.0) {   /* a helix: the crowns under the bin turn with the axial advance */
            double insulation, metal;
            bin_compliances(v, room, dent, tb, &insulation, &metal);
            compliance = insulation / kappa + metal;
        } else {                /* a ring: the compliance follows the history alone (cached) */
            compliance = v->bin_compliance_insulation[i] / kappa + v->bin_compliance_metal[i];
        }
        trial = approach / compliance;   /* per unit length */
        *engaged = length;
        if (!v->cutting || dent < g->p_cut * (1.0 - 1e-12))  /* rounding: p_cut reached */
            limit_dent = kappa * h_ins * (v->tip_width + 2.0 * dent * (tb + mu));
        if (v->cutting) limit_cut = kappa * (v->insulation_fracture_energy + h_ins * v->tip_width + 2.0 * mu * h_ins * dent);
        cutting_yields = limit_cut <= limit_dent;  /* on a tie the cut */
        limit = cutting_yields ? limit_cut : limit_dent;
        hardening = cutting_yields ? 0.0 : 2.0 * kappa * h_ins * (tb + mu);
        if (trial >= limit * (1.0 - ON_LIMIT)) {
            /* the excess approach the yielding element takes (C frozen); with hardening h its flow
             * force rises by h times its share: the force is limit + h taken, the elastic force left */
            const double excess = GREATER(trial - limit, 0.0) * compliance;
            double taken;
            if (cutting_yields) {
                taken = LESSER(excess, room);
                *cut_out = cut + taken;
            } else {
                taken = LESSER(excess / (1.0 + hardening * compliance), v->cutting ? LESSER(g->p_cut - dent, room) : room);
                *dent_out = dent + taken;
            }
            force = LESSER(trial, limit + hardening * taken);
            tangent = hardening > 0.0 ? 1.0 / (compliance + 1.0 / hardening) : 0.0;
        } else {
            force = trial;
            tangent = 1.0 / compliance;
        }
        *stiffness = length * tangent * g->re / radius;   /* d depth_i / d delta = re / radius */
        return length * force;
    }
}

/* The pending dent and the load of strand k's crown; returns its force [N]. */
static double strand_load(const ModelVariables *v, const Edge *g, int k, double *stiffness, double *dent_out,
                          double *area_out) {
    const double rc = v->conductor_diameter / 2.0, r_s = v->aluminium_strand_diameter / 2.0;
    /* the strand's centre: the conductor's centre and the crown's angle, turned by the lay's offset */
    const double cos_k = v->strand_cos[k] * g->cos_offset - v->strand_sin[k] * g->sin_offset;
    const double sin_k = v->strand_sin[k] * g->cos_offset + v->strand_cos[k] * g->sin_offset;
    const double cx = v->conductor_centre[0] + (rc - r_s) * cos_k;
    const double cy = v->conductor_centre[1] + (rc - r_s) * sin_k;
    const double normal = cx * g->cos_t + cy * g->sin_t, lateral = cy * g->cos_t - cx * g->sin_t;
    const double dent = v->strand_dent[k], q = normal + r_s - g->re;
    double force;
    *dent_out = dent;
    *stiffness = 0.0;
    *area_out = 0.0;
    if (q - dent <= 0.0 || fabs(lateral) > g->tan_clip * g->re || normal <= 0.0) return 0.0;
    force = (q - dent) / v->strand_compliance[k];
    if (force >= v->strand_limit[k] * (1.0 - ON_LIMIT)) {
        double da;
        const double yielded = crown_yield_dent(v, q, dent);
        const double area = crown_area(v, yielded, &da);
        const double c = crown_compliance_of_area(v, area);
        *dent_out = yielded;
        *area_out = area;
        force = v->conductor_flow_pressure * area;
        /* dF/dq on the flow curve: F = H A(D), q = D + C(A) H A */
        *stiffness = v->conductor_flow_pressure * da / (1.0 + v->conductor_flow_pressure * 0.5 * c * da);
    } else {
        *area_out = v->strand_limit[k] / v->conductor_flow_pressure;
        *stiffness = 1.0 / v->strand_compliance[k];
    }
    return force;
}


static void refresh_bin(ModelVariables *v, int i, double crown_offset) {
    const double residue = fmax(v->bin_thickness[i] + valley_depth(v, i, crown_offset) - v->bin_cut[i] - v->bin_dent[i], 0.0);
    bin_compliances(v, residue, v->bin_dent[i], tan_beta(v), &v->bin_compliance_insulation[i], &v->bin_compliance_metal[i]);
}

static void refresh_strand(ModelVariables *v, int k) {
    double da;
    const double area = crown_area(v, v->strand_dent[k], &da);
    v->strand_compliance[k] = crown_compliance_of_area(v, area);
    v->strand_limit[k] = v->conductor_flow_pressure * area;
}

/* The history every element would commit at one depth: the visited bins' (by index) and the strands'. */
typedef struct {
    Edge edge;
    double cut[MAX_BINS], dent[MAX_BINS], strand[MAX_STRANDS];
} Pending;

/* The load at depth delta, each element with its pending yield (kept in *pending when given). */
static Load load_at(const ModelVariables *v, double delta, double kappa, Pending *pending) {
    Load load = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1};
    const Edge g = edge_at(v, delta, kappa);
    int j, k;
    if (pending) pending->edge = g;
    for (j = 0; j < g.count; j++) {
        const int i = (g.first + j) % v->ring_bins;
        double stiffness, engaged, cut, dent;
        const double force = bin_load(v, &g, i, &stiffness, &engaged, &cut, &dent);
        load.force += force;
        load.insulation_force += force;
        load.stiffness += stiffness;
        load.engaged += engaged;
        if (pending) {
            pending->cut[i] = cut;
            pending->dent[i] = dent;
        }
    }
    for (k = 0; k < v->outer_strand_count; k++) {
        double stiffness = 0.0, dent = v->strand_dent[k], area = 0.0;
        const double force = delta > 0.0 ? strand_load(v, &g, k, &stiffness, &dent, &area) : 0.0;
        if (force > 0.0) {
            load.force += force;
            load.strand_force += force;
            load.stiffness += stiffness;
            load.strand_area += area;
            if (area > 0.0) load.strand_pressure = GREATER(load.strand_pressure, force / area);
        }
        if (dent > load.worst_dent) {
            load.worst_dent = dent;
            load.worst_strand = k;
        }
        if (pending) pending->strand[k] = dent;
    }
    return load;
}

/* Store the pending history (cuts, dents and strands' dents never recede) and renew the caches of
 * what moved; returns whether anything did. */
static int commit(ModelVariables *v, const Pending *pending) {
    const Edge *g = &pending->edge;
    int j, k, changed = 0;
    for (j = 0; j < g->count; j++) {
        const int i = (g->first + j) % v->ring_bins;
        if (pending->cut[i] != v->bin_cut[i] || pending->dent[i] != v->bin_dent[i]) {
            changed = 1;
            v->bin_cut[i] = pending->cut[i];
            v->bin_dent[i] = pending->dent[i];
            refresh_bin(v, i, g->crown_offset);
        }
    }
    for (k = 0; k < v->outer_strand_count; k++) {
        if (pending->strand[k] != v->strand_dent[k]) {
            changed = 1;
            v->strand_dent[k] = pending->strand[k];
            refresh_strand(v, k);
        }
    }
    return changed;
}

/* The depth of the edge net of bending, delta = delta0 - C_b F(delta), by Newton from delta0 (no warm
 * start: the result is a function of the input and the history alone), kept in the bracket; the
 * solution is the last depth evaluated, within 0.01 pm of the root; *load and *pending are there. */
static double solve_depth(const ModelVariables *v, double kappa, Load *load, Pending *pending) {
    const double delta0 = v->x - v->gap, cb = compliance_bend(v);
    double lo, hi, delta = delta0;
    int k;
    *load = load_at(v, delta0, kappa, pending);
    if (cb <= 0.0 || delta0 <= 0.0) return delta0;
    hi = delta0;
    lo = delta0 - cb * load->force;
    for (k = 0; k < NEWTON_ITERATIONS; k++) {
        const double g = delta - delta0 + cb * load->force;   /* increasing in delta */
        double next;
        if (g > 0.0) hi = delta; else lo = delta;
        if (g == 0.0) break;
        next = delta - g / (1.0 + cb * load->stiffness);
        if (!(next >= lo && next <= hi)) next = 0.5 * (lo + hi);
        if (fabs(next - delta) <= 1e-14) break;   /* 0.01 pm */
        delta = next;
        *load = load_at(v, delta, kappa, pending);
    }
    return delta;
}

/* ---- the ring's statistics and the strip */

typedef struct {
    double residue_max, residue_mean, through_fraction, ligament_area;
} Ring;

/* Residues over the crowns' circle around the ring at the last commit (a helix: each angle's worst over
 * its completed passes, the uncut thickness before the first) and the ligament the pull tears:
 * r (Rc + r / 2) per radian of each bin. */
static Ring ring_statistics(const ModelVariables *v) {
    Ring ring = {0.0, 0.0, 0.0, 0.0};
    const int n = v->ring_bins;
    const double rc = v->conductor_diameter / 2.0, width = bin_width(v);
    int i, through = 0;
    double sum = 0.0;
    for (i = 0; i < n; i++) {
        const double own = v->bin_thickness[i] - v->bin_cut[i] - v->bin_dent[i];
        const double r = v->pitch > 0.0 ? (v->bin_worst_residue[i] >= 0.0 ? v->bin_worst_residue[i] : v->bin_thickness[i])
                                        : (own > RESIDUE_THROUGH ? own : 0.0);
        ring.residue_max = fmax(ring.residue_max, r);
        ring.ligament_area += r * (rc + 0.5 * r) * width;
        sum += r;
        through += r <= v->residue_tolerance;
    }
    ring.residue_mean = sum / (double)n;
    ring.through_fraction = (double)through / (double)n;
    return ring;
}

/* ring_statistics of the present history, kept in v->ring_cache until a commit moves it */
static Ring ring_of(ModelVariables *v) {
    Ring ring;
    if (v->ring_cache[0] != 0.0) {
        ring.residue_max = v->ring_cache[1];
        ring.residue_mean = v->ring_cache[2];
        ring.through_fraction = v->ring_cache[3];
        ring.ligament_area = v->ring_cache[4];
        return ring;
    }
    ring = ring_statistics(v);
    v->ring_cache[0] = 1.0;
    v->ring_cache[1] = ring.residue_max;
    v->ring_cache[2] = ring.residue_mean;
    v->ring_cache[3] = ring.through_fraction;
    v->ring_cache[4] = ring.ligament_area;
    return ring;
}

/* A helical cut: a bin whose nearest pass of the edge's middle is a new one has its last pass
 * completed: its residue is kept as the bin's worst and the bin meets fresh material. */
static void retire_passes(ModelVariables *v) {
    const double width = bin_width(v), crown_offset = crown_rotation(v);
    int i;
    for (i = 0; i < v->ring_bins; i++) {
        const double pass = floor((v->blade_angle - ((double)i + 0.5) * width) / TWO_PI + 0.5);
        if (pass > v->bin_turn[i]) {
            const double own = v->bin_thickness[i] - v->bin_cut[i] - v->bin_dent[i];
            v->bin_worst_residue[i] = fmax(v->bin_worst_residue[i], own > RESIDUE_THROUGH ? own : 0.0);
            v->bin_turn[i] = pass;
            v->ring_cache[0] = 0.0;
            v->commit_memo[0] = 0.0;
            v->bin_cut[i] = 0.0;
            v->bin_dent[i] = 0.0;
            refresh_bin(v, i, crown_offset);
        }
    }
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
    if (v->pitch < 0.0 || (v->pitch > 0.0 && v->pitch < MIN_PITCH))
        return fw_invalid(m, "pitch", v->pitch, "must be 0 (a ring cut) or at least 2e-4 m/rev (a helix clear of its last pass's kerf)");
    if (!(v->steel_core_diameter < v->conductor_diameter))
        return fw_invalid(m, "steel_core_diameter", v->steel_core_diameter, "must be smaller than conductor_diameter");
    if (!(v->steel_strand_diameter <= v->steel_core_diameter))
        return fw_invalid(m, "steel_strand_diameter", v->steel_strand_diameter, "must not exceed steel_core_diameter");
    if (!(v->aluminium_strand_diameter < v->conductor_diameter / 2.0))
        return fw_invalid(m, "aluminium_strand_diameter", v->aluminium_strand_diameter, "must be smaller than the conductor's radius");
    if (!(v->eccentricity >= 0.0 && v->eccentricity <= v->insulation_thickness - 1e-5))
        return fw_invalid(m, "eccentricity", v->eccentricity, "must lie in [0, insulation_thickness - 1e-5] m: the conductor inside its insulation");
    if (!(v->eccentricity < v->conductor_diameter / 2.0))
        return fw_invalid(m, "eccentricity", v->eccentricity, "must be smaller than the conductor's radius");
    if (v->ring_bins < 36 || v->ring_bins > MAX_BINS)
        return fw_invalid(m, "ring_bins", (double)v->ring_bins, "must lie in [36, 720]");
    if (v->outer_strand_count < 3 || v->outer_strand_count > MAX_STRANDS)
        return fw_invalid(m, "outer_strand_count", (double)v->outer_strand_count, "must lie in [3, 40]");
    if (!(cos(v->lay_angle - v->edge_tilt) > 0.1))
        return fw_invalid(m, "edge_tilt", v->edge_tilt, "must keep |lay_angle - edge_tilt| below 84 deg (the crown's curvature)");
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
    const double tb = tan(v->blade_wedge_angle / 2.0), r_out = outer_radius(v), t = v->insulation_thickness;
    const double width = bin_width(v);
    double da;
    int i, k;
    prepare_crown_nodes();
    v->EI = bending_stiffness(v);
    v->k_bend = v->span > 0.0 ? 3.0 * v->EI / pow(v->span, 3) : K_BEND_RIGID;
    v->tip_width = 2.0 * v->blade_tip_radius * cos(v->blade_wedge_angle / 2.0);
    v->insulation_flow_pressure = (2.0 + PI) * v->insulation_yield_stress / sqrt(3.0);
    v->conductor_flow_pressure = (2.0 + PI) * v->aluminium_yield_stress / sqrt(3.0);
    {
        const double p_cut = v->insulation_fracture_energy / (2.0 * v->insulation_flow_pressure * tb);
        const double chord = fmin(2.0 * sqrt(2.0 * r_out * t - t * t) / cos(v->edge_tilt), v->blade_edge_length);
        v->cut_force_per_length = v->insulation_fracture_energy + v->insulation_flow_pressure * v->tip_width +
                                  2.0 * v->flank_friction * v->insulation_flow_pressure * p_cut;
        v->cutting_resistance = v->cut_force_per_length * chord;
    }
    v->k_insulation = 0.01 / layer_compliance(t, v->tip_width, v->E_insulation, v->nu_insulation);
    v->k_conductor = 1.0 / crown_compliance_of_area(v, crown_area(v, 10e-6, &da));
    for (i = 0; i < MAX_BINS; i++) {
        const double phi = ((double)i + 0.5) * width, rc = v->conductor_diameter / 2.0;
        /* the bin's angle seen from the conductor's centre, to first order in e / Rc */
        v->bin_crown_angle[i] = phi - v->eccentricity / rc * sin(phi - v->eccentricity_angle) - v->strand_phase;
        v->bin_cut[i] = 0.0;
        v->bin_dent[i] = 0.0;
        v->bin_turn[i] = 0.0;
        v->bin_worst_residue[i] = -1.0;   /* no completed pass */
        v->bin_cos[i] = i < v->ring_bins ? cos(phi) : 0.0;
        v->bin_sin[i] = i < v->ring_bins ? sin(phi) : 0.0;
        v->bin_thickness[i] = i < v->ring_bins ? local_thickness(v, phi) : 0.0;
        v->bin_metal_depth[i] = i < v->ring_bins ? v->bin_thickness[i] + valley_depth(v, i, 0.0) : 0.0;
        if (i < v->ring_bins) refresh_bin(v, i, 0.0);
    }
    for (k = 0; k < MAX_STRANDS; k++) {
        const double phi = v->strand_phase + TWO_PI * (double)k / (double)v->outer_strand_count;
        v->strand_cos[k] = cos(phi);
        v->strand_sin[k] = sin(phi);
        v->strand_dent[k] = 0.0;
        if (k < v->outer_strand_count) refresh_strand(v, k);
    }
    v->conductor_centre[0] = v->eccentricity * cos(v->eccentricity_angle);
    v->conductor_centre[1] = v->eccentricity * sin(v->eccentricity_angle);
    v->ring_cache[0] = 0.0;
    v->commit_memo[0] = 0.0;
    v->stripped_length = 0.0;
    v->strip_state = 0;
    v->strip_force_required = 0.0;
}

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    const ModelVariables *v = &m->v;
    (void)t;
    (void)x;
    dx[STATE_stripped_length] = v->strip_state == 1 ? v->strip_speed : 0.0;
    dx[STATE_blade_angle] = TWO_PI * v->rotation_speed;
}

void model_begin_step(ModelInstance *m) { m->v.unevenness = unevenness_at(&m->v); }

void model_after_substep(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    const double kappa = v->stiffness_scale * v->unevenness;
    (void)t;
    /* the strip, on the history before this commit: the pull starts once switched on if the ligament
     * left tears at strip_force, else it fails; it ends once strip_length is reached (within the
     * substep's advance) */
    if (v->strip_state == 0 && v->stripping) {
        const Ring ring = ring_of(v);
        v->strip_force_required = v->insulation_tensile_strength * ring.ligament_area;
        v->strip_state = v->strip_force_required <= v->strip_force ? 1 : 3;
    } else if (v->strip_state == 1 && v->stripped_length >= v->strip_length) {
        v->strip_state = 2;
    }
    if (v->pitch > 0.0) retire_passes(v);
    /* commit the history at the solved depth: cuts, dents and strands' dents never recede. A commit
     * that moved nothing, with the input, the material and the angle as they were, would move nothing
     * again (the held input's substeps): skipped, to the bit the same */
    if (v->commit_memo[0] != 0.0 && v->commit_memo[1] == v->x && v->commit_memo[2] == kappa &&
        v->commit_memo[3] == v->blade_angle)
        return;
    {
        Load load;
        Pending pending;
        int changed;
        (void)solve_depth(v, kappa, &load, &pending);
        changed = commit(v, &pending);
        if (changed) v->ring_cache[0] = 0.0;
        v->commit_memo[0] = changed ? 0.0 : 1.0;
        v->commit_memo[1] = v->x;
        v->commit_memo[2] = kappa;
        v->commit_memo[3] = v->blade_angle;
    }
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    const double kappa = v->stiffness_scale * unevenness_at(v);  /* x may have been set since the step */
    const double cb = compliance_bend(v);
    Load load;
    const double delta = solve_depth(v, kappa, &load, NULL);
    const Ring ring = ring_of(v);
    const int here = (int)floor((v->blade_angle - TWO_PI * floor(v->blade_angle / TWO_PI)) / bin_width(v)) % v->ring_bins;
    double stiffness, engaged, cut, dent;
    (void)t;
    {   /* the bin under the edge's middle, pending */
        const Edge g = edge_at(v, delta, kappa);
        (void)bin_load(v, &g, here, &stiffness, &engaged, &cut, &dent);
    }
    v->f = load.force;
    v->bending_deflection = cb * load.force;
    v->depth = fmax(v->x - v->gap - v->bending_deflection, 0.0);
    v->contact_stiffness = load.stiffness > 0.0 ? 1.0 / (1.0 / load.stiffness + cb) : 0.0;
    v->engaged_length = load.engaged;
    v->strand_force = load.strand_force;
    v->layer = load.strand_force > 0.0 ? 2 : load.force > 0.0 ? 1 : 0;
    v->cut_depth = cut;
    v->plastic_depth = dent;
    {
        const double own = v->bin_thickness[here] - cut - dent;
        v->residue = own > RESIDUE_THROUGH ? own : 0.0;
    }
    v->contact_width = v->tip_width + 2.0 * dent * tan_beta(v);
    v->contact_pressure = load.strand_force > 0.0 ? load.strand_pressure
                          : load.engaged > 0.0 ? load.insulation_force / (load.engaged * v->contact_width) : 0.0;
    v->conductor_damage = load.worst_dent;
    if (load.worst_strand >= 0 && load.worst_dent > 0.0) {
        const double phi = v->strand_phase + (v->pitch > 0.0 ? crown_rotation(v) : 0.0) +
                           TWO_PI * (double)load.worst_strand / (double)v->outer_strand_count;
        v->worst_dent_angle = phi - TWO_PI * floor(phi / TWO_PI);
    } else {
        v->worst_dent_angle = 0.0;
    }
    v->residue_max = ring.residue_max;
    v->residue_mean = ring.residue_mean;
    v->cut_through_fraction = ring.through_fraction;
    v->unevenness = kappa / v->stiffness_scale;
}
