/* Quadcopter model core for one vehicle; see quad_model.h. The physics itself is written
 * once, in quad_physics.h, which the batch core's lane loops use too. */
#include "quad_model.h"

#include "quad_parameters.h" /* generated from model.toml: the extensions' defaults */
#include "quad_physics.h"

double quad_rad_per_s(double n_rpm)
{
    return phys_rad_per_s(n_rpm);
}

void quad_params_defaults(QuadParams *par)
{
#define SET_DEFAULT(name, value) par->name = value;
    QUAD_EXTENSION_DEFAULTS(SET_DEFAULT)
#undef SET_DEFAULT
}

void quad_controls(const QuadParams *par, const double inputs[4], QuadControls *out)
{
    phys_controls(par, inputs, out);
}

void quad_set_disturbances(QuadControls *u, const double wind_E[3], const double F_E[3],
                           const double M_B[3])
{
    phys_set_disturbances(u, wind_E, F_E, M_B);
}

void quad_rotation_matrix(const double quat[4], double R[9])
{
    phys_rotation(quat, R);
}

void quad_derivatives(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                      const double x[QUAD_NX], double dx[QUAD_NX])
{
    QuadInverses inv;
    phys_inverses(par, &inv);
    phys_derivatives(par, &inv, form, phys_features(par, u), u, x, dx);
}

void quad_normalise_state(double x[QUAD_NX])
{
    phys_normalise_quaternion(x);
}

void quad_derivatives_any_norm(const QuadParams *par, QuadFormulation form,
                               const QuadControls *u, const double x[QUAD_NX],
                               double dx[QUAD_NX])
{
    phys_derivatives_any_norm(par, form, u, x, dx);
}

void quad_rk4_step(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                   double x[QUAD_NX], double h)
{
    QuadInverses inv;
    phys_inverses(par, &inv);
    phys_rk4_step(par, &inv, form, phys_features(par, u), u, x, h);
}

long quad_substep_count(double H, double h_max)
{
    return phys_substep_count(H, h_max);
}

void quad_begin_integration(const QuadParams *par, const QuadControls *u, double x[QUAD_NX])
{
    phys_set_rotors(phys_features(par, u), u, x);
}

void quad_substep(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                  double x[QUAD_NX], double h)
{
    const QuadFeatures f = phys_features(par, u);
    QuadInverses inv;
    phys_inverses(par, &inv);
    phys_rk4_step(par, &inv, form, f, u, x, h);
    if (f.ground) phys_ground_contact(par, form, f, u, x);
}

void quad_integrate(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                    double x[QUAD_NX], double H, double h_max)
{
    phys_integrate(par, form, u, x, H, h_max);
}

void quad_quat_from_euler(const QuadEuler *eta, double quat[4])
{
    phys_quat_from_euler(eta, quat);
}

void quad_euler_from_quat(const double quat[4], QuadEuler *eta)
{
    phys_euler_from_quat(quat, eta);
}

void quad_state_from_pose(const QuadParams *par, QuadFormulation form, const double xi[3],
                          const QuadEuler *eta, const double xi_dot[3],
                          const double omega_B[3], const QuadControls *u, double x[QUAD_NX])
{
    phys_state_from_pose(par, form, xi, eta, xi_dot, omega_B, u, x);
}

double quad_cell_ocv(double SoC)
{
    return phys_cell_ocv(SoC);
}

int quad_motorised(const QuadParams *par)
{
    return EXTENDED && par->input_mode == QUAD_THROTTLE_INPUT;
}

int quad_battery_empty(const double x[QUAD_NX])
{
    return phys_battery_empty(x);
}

void quad_velocities(QuadFormulation form, const double x[QUAD_NX], double xi_dot[3],
                     double v_B[3])
{
    phys_velocities(form, x, xi_dot, v_B);
}

void quad_outputs(const QuadParams *par, QuadFormulation form, const double x[QUAD_NX],
                  const QuadControls *c, QuadOutputs *out)
{
    phys_outputs(par, form, x, c, out);
}

int quad_state_is_finite(const double x[QUAD_NX])
{
    return phys_state_is_finite(x);
}
