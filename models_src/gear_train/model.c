/* GearTrain equations for the shared framework; specification: GearTrain.mo (same equations).
 *
 * States (order of variables.toml): w, phi (rotor), mesh_deflection, w_gear (output gear and screw).
 * mesh_model 1 (quasi-static): rigid chain on J_eq; mesh_deflection stays 0, w_gear follows w/ratio;
 *   the mesh deflection is a load-dependent transmission error in x.
 * mesh_model 2 (compliant): rotor and gear coupled by the mesh spring-damper with backlash.
 *   The gear angle is not a state: theta_gear = phi/ratio - mesh_deflection/r_base_gear. With the
 *   small relative displacement as the state, the framework's finite-difference Jacobian (perturbation
 *   1e-7 |state|) never straddles the backlash edge. With phi and theta_gear as states, perturbing
 *   phi (~300 rad over the travel) moved the contact by up to 0.15 um, more than the mesh deflection
 *   under light load: the Jacobian mixed contact and gap, Newton failed and the substep was halved.
 * Only the true blade position feeds through (from the force, by the axial chain; from the torque by the
 * quasi-static mesh's sub-nanometre transmission error); the rest comes from the states. */
#include <math.h>
#include "fmu_framework.h"

#define GT_PI 3.14159265358979323846

/* Everything the equations compute from one state vector. */
typedef struct {
    double alpha;         /* [rad/s2] dw/dt */
    double ddeflection;   /* [m/s] d(mesh_deflection)/dt */
    double dw_gear;       /* [rad/s2] */
    double k;             /* [N/m] mesh stiffness k(phi) */
    double delta;         /* [m] transmission error along the line of action */
    double F_mesh;        /* [N] tooth force along the line of action */
    double F_stop;        /* [N] end-stop force */
    double F;             /* [N] axial nut force */
    double tau_screw;     /* [N.m] screw torque on the gear shaft */
    double theta_gear;    /* [rad] output gear angle */
    double x;             /* [m] blade position (output) */
    double v;             /* [m/s] blade speed (output) */
} Eval;

static void evaluate(const ModelVariables *p, const double *s, Eval *e) {
    const double l = p->screw_lever;
    const double phi = s[STATE_phi], w = s[STATE_w];
    const double deflection = s[STATE_mesh_deflection], w_gear = s[STATE_w_gear];
    const double half_backlash = 0.5 * p->backlash;
    const double w_reg = p->v_reg * p->ratio / l; /* rotor speed equivalent of v_reg */
    double x_nut, v_nut, sgn_v;

    /* spur gear pair: stiffness varies at tooth frequency (docs/design.md spur gear pair) */
    e->k = p->k_mesh * (1.0 + p->k_variation * cos((double)p->z_pinion * phi));

    /* nut position and speed: rigid chain (1) or gear states (2) */
    if (p->mesh_model == 1) {
        x_nut = p->x_start + l * phi / p->ratio;
        v_nut = l * w / p->ratio;
    } else {
        x_nut = p->x_start + l * (phi / p->ratio - deflection / p->r_base_gear);
        v_nut = l * w_gear;
    }
    sgn_v = fw_smooth_sign(v_nut, p->v_reg);

    /* carriage: end stops (penalty spring + damper beyond the travel), viscous, Coulomb */
    if (x_nut > p->x_max) e->F_stop = p->k_stop * (x_nut - p->x_max) + p->d_stop * v_nut;
    else if (x_nut < p->x_min) e->F_stop = p->k_stop * (x_nut - p->x_min) + p->d_stop * v_nut;
    else e->F_stop = 0.0;
    e->F = p->f + p->c_carriage * v_nut + p->F_coulomb * sgn_v + e->F_stop;

    /* lead screw Tr8x2: tau = l F + l (1/eta - 1) |F| sgn(v) (self-locking for eta < 0.5) */
    e->tau_screw = l * e->F + l * (1.0 / p->eta_screw - 1.0) * fabs(e->F) * sgn_v;

    if (p->mesh_model == 1) {
        const double tau_pinion = e->tau_screw / p->ratio;
        const double tau_load = tau_pinion + (1.0 / p->eta_gear - 1.0) * fabs(tau_pinion) * fw_smooth_sign(w, w_reg);
        e->alpha = (p->tau - p->b_motor * w - tau_load) / p->J_eq;
        e->ddeflection = 0.0;
        e->dw_gear = e->alpha / p->ratio;
        e->F_mesh = (e->tau_screw + p->J_gear_total * e->alpha / p->ratio) / p->r_base_gear;
        e->delta = e->F_mesh / e->k + half_backlash * fw_smooth_sign(e->F_mesh, p->F_backlash_reg);
        e->theta_gear = phi / p->ratio - e->delta / p->r_base_gear;
        e->x = p->x_start + l * e->theta_gear;
        e->v = v_nut;
    } else {
        const double delta_dot = p->r_base_pinion * w - p->r_base_gear * w_gear;
        double tau_mesh, tau_loss;
        e->delta = deflection;
        if (e->delta > half_backlash) e->F_mesh = e->k * (e->delta - half_backlash) + p->c_mesh * delta_dot;
        else if (e->delta < -half_backlash) e->F_mesh = e->k * (e->delta + half_backlash) + p->c_mesh * delta_dot;
        else e->F_mesh = 0.0;
        tau_mesh = p->r_base_pinion * e->F_mesh;
        tau_loss = (1.0 / p->eta_gear - 1.0) * fabs(tau_mesh) * fw_smooth_sign(w, w_reg);
        e->alpha = (p->tau - p->b_motor * w - tau_mesh - tau_loss) / p->J_motor;
        e->ddeflection = delta_dot;
        e->dw_gear = (p->r_base_gear * e->F_mesh - e->tau_screw) / p->J_gear_total;
        e->theta_gear = phi / p->ratio - deflection / p->r_base_gear;
        e->x = x_nut;
        e->v = v_nut;
    }
    /* the blade behind the gear side: the nut's play side and the axial deflection under the nut force */
    e->x -= 0.5 * p->nut_play * fw_smooth_sign(e->F, p->F_play_reg) + e->F / p->axial_stiffness;
}

static void gather(const ModelVariables *v, double *s) {
    s[STATE_w] = v->w;
    s[STATE_phi] = v->phi;
    s[STATE_mesh_deflection] = v->mesh_deflection;
    s[STATE_w_gear] = v->w_gear;
}

/* Explicit RK4 is stable on the imaginary axis for |h lambda| <= 2 sqrt(2) (Hairer & Wanner, Solving
 * Ordinary Differential Equations II, sec. IV.2): the lightly damped mesh mode's limit */
#define RK4_IMAGINARY_STABILITY 2.8284271247461903

/* [rad/s] the compliant mesh's mode at its stiffest, k_mesh (1 + k_variation) on m_eq (as model_initialize) */
static double stiffest_mesh_mode(const ModelVariables *v) {
    const double l = v->lead / (2.0 * GT_PI), r_gear = v->ratio * v->r_base_pinion;
    const double j_gear_total = v->J_gear + v->m_carriage * l * l;
    const double m_eq = 1.0 / (v->r_base_pinion * v->r_base_pinion / v->J_motor + r_gear * r_gear / j_gear_total);
    return sqrt(v->k_mesh * (1.0 + v->k_variation) / m_eq);
}

FwStatus model_check_parameters(ModelInstance *m) {
    const ModelVariables *v = &m->v;
    /* the compliant mesh under RK4 diverges on substeps beyond its stability limit (it did at the 50 us
     * default, after 12 ms of growing nonsense); the L-stable SDIRK3 damps the mode instead. The
     * quasi-static mesh's stiffness (the regularised friction under load) depends on the load: not here */
    if (v->mesh_model == 2 && v->solver_method == SOLVER_RK4 &&
        v->solver_step * stiffest_mesh_mode(v) > RK4_IMAGINARY_STABILITY) {
        fw_log(m, FW_ERROR,
               "invalid value %g for variable 'solver_step' [s]: explicit RK4 (solver_method 1) on the compliant "
               "mesh (mesh_model 2) is unstable on substeps above 2.83 / omega = %g s (the mesh mode, omega = %g "
               "rad/s at its stiffest); take a shorter solver_step or the L-stable SDIRK3 (solver_method 2)",
               v->solver_step, RK4_IMAGINARY_STABILITY / stiffest_mesh_mode(v), stiffest_mesh_mode(v));
        return FW_ERROR;
    }
    /* the table checks the declared ranges; these are the physical limits across parameters */
    if (!(v->eta_gear > 0.0 && v->eta_gear <= 1.0)) {
        fw_log(m, FW_ERROR, "invalid value %g for variable 'eta_gear' [1]: an efficiency must lie in (0, 1]",
               v->eta_gear);
        return FW_ERROR;
    }
    if (!(v->eta_screw > 0.0 && v->eta_screw <= 1.0)) {
        fw_log(m, FW_ERROR, "invalid value %g for variable 'eta_screw' [1]: an efficiency must lie in (0, 1]",
               v->eta_screw);
        return FW_ERROR;
    }
    if (!(v->k_variation >= 0.0 && v->k_variation < 1.0)) {
        fw_log(m, FW_ERROR,
               "invalid value %g for variable 'k_variation' [1]: must lie in [0, 1) so that the mesh stiffness "
               "k_mesh (1 + k_variation cos(z_pinion phi)) stays positive", v->k_variation);
        return FW_ERROR;
    }
    if (!(v->x_max > v->x_min)) {
        fw_log(m, FW_ERROR, "invalid values x_min = %g m, x_max = %g m: the travel needs x_max > x_min", v->x_min,
               v->x_max);
        return FW_ERROR;
    }
    if (v->x_start < v->x_min || v->x_start > v->x_max) {
        fw_log(m, FW_ERROR, "invalid value %g for variable 'x_start' [m]: must lie in the travel [%g, %g]",
               v->x_start, v->x_min, v->x_max);
        return FW_ERROR;
    }
    return FW_OK;
}

void model_initialize(ModelInstance *m) {
    ModelVariables *v = &m->v;
    v->screw_lever = v->lead / (2.0 * GT_PI);
    {   /* screw E A / l, nut, bearing and frame in series along the feed */
        const double area = GT_PI * v->screw_root_diameter * v->screw_root_diameter / 4.0;
        v->axial_stiffness = 1.0 / (v->screw_free_length / (v->E_screw * area) + 1.0 / v->k_nut_axial +
                                    1.0 / v->k_bearing_axial + 1.0 / v->k_frame_axial);
    }
    v->encoder_resolution = v->lead / ((double)v->encoder_counts * v->ratio);
    v->r_base_gear = v->ratio * v->r_base_pinion;
    v->J_gear_total = v->J_gear + v->m_carriage * v->screw_lever * v->screw_lever;
    v->J_eq = v->J_motor + v->J_gear_total / (v->ratio * v->ratio);
    v->reflected_inertia = v->J_eq * (v->ratio / v->screw_lever) * (v->ratio / v->screw_lever);
    v->m_eq = 1.0 / (v->r_base_pinion * v->r_base_pinion / v->J_motor +
                     v->r_base_gear * v->r_base_gear / v->J_gear_total);
    v->c_mesh = 2.0 * v->zeta_mesh * sqrt(v->k_mesh * v->m_eq);
    v->mesh_frequency = sqrt(v->k_mesh / v->m_eq) / (2.0 * GT_PI);
    /* rotor and gear start at rest; compliant mesh: the gear at deflection_start in the backlash */
    v->w = 0.0;
    v->phi = 0.0;
    v->mesh_deflection = v->mesh_model == 2 ? v->deflection_start : 0.0;
    v->w_gear = 0.0;
}

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    Eval e;
    (void)t;
    evaluate(&m->v, x, &e);
    dx[STATE_phi] = x[STATE_w];
    dx[STATE_w] = e.alpha;
    dx[STATE_mesh_deflection] = e.ddeflection;
    dx[STATE_w_gear] = e.dw_gear;
}

void model_begin_step(ModelInstance *m) { (void)m; /* nothing depends on the inputs alone */ }

void model_after_substep(ModelInstance *m, double t) {
    (void)m;
    (void)t;
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    double s[N_STATES_ALLOC];
    Eval e;
    (void)t;
    gather(v, s);
    evaluate(v, s, &e);
    v->x = e.x;
    v->v = e.v;
    {   /* the encoder counts whole steps of the motor angle (floor: a count changes at its edge) */
        const double count = 2.0 * GT_PI / (double)v->encoder_counts;
        v->x_encoder = v->x_start + v->screw_lever * floor(v->phi / count) * count / v->ratio;
    }
    v->theta_gear = e.theta_gear;
    v->mesh_force = e.F_mesh;
    v->transmission_error = e.delta;
    v->mesh_stiffness = e.k;
    v->nut_force = e.F;
    v->stop_force = e.F_stop;
    v->screw_torque = e.tau_screw;
}
