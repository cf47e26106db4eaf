/*
 * C port of the single-axis path of taguchi_tune.plant._kernel.run_kernel (n_axes = 1, no
 * coupling), for bench/kernel_c_vs_numba.py: the same model (position loop, DAC rounding,
 * one-sample delay, drive speed PI with torque limit and I2t, current/torque-filter lag,
 * two-mass plant by its exact ZOH matrices, Coulomb/Stribeck friction with its variations,
 * ripple, cogging, run-out, gravity, encoder noise and quantization, trips including the
 * vibration alarm), the same noise generator (splitmix64 seed, xorshift64*, Irwin-Hall
 * normals) and the same arithmetic in the same order, so the outputs agree to rounding.
 *
 * The ZOH matrices phi (5x5) and gam (5x3) of each lane are inputs, as in the numba kernel's
 * shared-plant path (taguchi_tune.plant._numerics.discretize computes them).
 * Parameter indices: taguchi_tune.plant._layout (checked by the bench script).
 * Build: cc -O2 -shared -fPIC -o libaxis.so axis_kernel.c -lm
 */
#include <math.h>
#include <stdint.h>

enum {
    J_MOTOR = 0, J_LOAD, K_SHAFT, C_SHAFT, B_MOTOR, B_LOAD, TAU_CURRENT, KP_SPEED, KI_SPEED,
    TORQUE_PEAK, TORQUE_RATED, W_FULL, COUNTS_PER_REV, SHIFT, DAC_MAX, FC_POS, FC_NEG,
    STICTION_RATIO, W_STRIBECK, W_EPS, FRIC_VAR, FRIC_PERIOD, FRIC_PHASE, COG_AMP, COG_PER_REV,
    RIPPLE_AMP, RIPPLE_PER_REV, SCREW_AMP, SCREW_PHASE, OFFSET_W, VNOISE_W, ENC_NOISE, QUANTIZE,
    DAC_ROUND, FE_LIMIT, OVERSPEED_W, OVERLOAD_S, DELAY_SUB, BALL_AMP, BALL_PER_REV, BALL_PHASE,
    FRIC_STEP, FRIC_STEP_PERIOD, VIB_LEVEL, VIB_TAU, N_PARAMS
};

int axis_n_params(void) { return N_PARAMS; }

/* Python's max(a, b) / min(a, b): the first argument unless the second is larger/smaller. */
static inline double pmax(double a, double b) { return b > a ? b : a; }
static inline double pmin(double a, double b) { return b < a ? b : a; }

static const double TWO_PI = 6.283185307179586;
static const double INV_TWO_PI = 1.0 / 6.283185307179586;
static const double PI = 3.141592653589793;
static const double S3 = -1.0 / 6.0, S5 = 1.0 / 120.0, S7 = -1.0 / 5040.0,
                    S9 = 1.0 / 362880.0, S11 = -1.0 / 39916800.0, S13 = 1.0 / 6227020800.0;

static inline double fast_sin(double x) {
    double r = x - floor(x * INV_TWO_PI + 0.5) * TWO_PI;
    r = pmax(pmin(r, PI - r), -PI - r);
    double r2 = r * r;
    return r * (1.0 + r2 * (S3 + r2 * (S5 + r2 * (S7 + r2 * (S9 + r2 * (S11 + r2 * S13))))));
}

static uint64_t splitmix(uint64_t seed) {
    uint64_t z = seed + 0x9E3779B97F4A7C15ULL;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z = z ^ (z >> 31);
    return z == 0 ? 1 : z;
}

static inline double next_uniform(uint64_t *state) {
    uint64_t x = *state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    *state = x;
    uint64_t r = x * 2685821657736338717ULL;
    return ((double)(r >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}

static inline double gauss(uint64_t *state) {
    double s = next_uniform(state) + next_uniform(state) + next_uniform(state)
               + next_uniform(state);
    return (s - 2.0) * 1.7320508075688772;
}

/* One axis, one lane: see run_kernel's docstring for the model and the timeline. */
static void run_one(
    const double *cm, int64_t n, const double *pp, const double *gg, double ext,
    const double *phi, const double *gam, int64_t seed, double ts, int64_t n_sub,
    int64_t log_every, int64_t trace_every, double *log_pos, double *log_load, double *trace,
    double *stats, int64_t *status, int64_t *trip_step)
{
    double x0, x1, x2, x3, x4;
    double dt = ts / (double)n_sub;
    double s_rip[64] = {0.0}, cog[64] = {0.0};  /* n_sub <= 64 (checked by the caller) */
    uint64_t rng = splitmix((uint64_t)seed);
    double rpc = TWO_PI / pp[COUNTS_PER_REV];
    double fric_k = TWO_PI / pp[FRIC_PERIOD];
    double step_k = pp[FRIC_STEP_PERIOD] > 0.0 ? 1.0 / pp[FRIC_STEP_PERIOD] : 0.0;
    double w_scale = pp[W_FULL] / pp[DAC_MAX];
    double hold = -ext;
    double integ, s_sum = 0.0, e_prev = 0.0, c_prev, dac_prev = 0.0, dac = 0.0, vnoise = 0.0;
    double heat = 0.0, tau_cmd = 0.0, fb_prev = 0.0, fb_pp = 0.0, vib = 0.0, fmul, screw;
    double w_last = 0.0, acc = 0.0, w_eps;
    double shift_div = pow(2.0, pp[SHIFT]);
    int64_t code = 0, last = -1;

    x0 = cm[0] * rpc;
    x2 = x0 - hold / pp[K_SHAFT];
    x1 = 0.0; x3 = 0.0;
    x4 = hold;
    integ = hold;
    c_prev = cm[0];
    {
        double fs = pmax(pp[FC_POS], pp[FC_NEG]) * pmax(pp[STICTION_RATIO], 1.0);
        w_eps = pmax(pp[W_EPS], 1.5 * fs * dt / (pp[J_LOAD] * 1.0));
    }
    for (int64_t k = 0; k < n; k++) {
        double g1 = pp[ENC_NOISE] > 0.0 ? gauss(&rng) : 0.0;
        double g2 = pp[VNOISE_W] > 0.0 ? gauss(&rng) : 0.0;
        fmul = 1.0;
        if (pp[FRIC_VAR] != 0.0)
            fmul += pp[FRIC_VAR] * fast_sin(x2 * fric_k + pp[FRIC_PHASE]);
        if (pp[BALL_AMP] != 0.0)
            fmul += pp[BALL_AMP] * fast_sin(x2 * pp[BALL_PER_REV] + pp[BALL_PHASE]);
        if (pp[FRIC_STEP] != 0.0) {
            double ph = x2 * step_k;
            fmul += (ph - floor(ph) < 0.5) ? pp[FRIC_STEP] : 0.0;
        }
        screw = 0.0;
        if (pp[SCREW_AMP] != 0.0)
            screw = pp[SCREW_AMP] * fast_sin(x2 + pp[SCREW_PHASE]);
        double pos = x0 / rpc + pp[ENC_NOISE] * g1;
        if (pp[QUANTIZE] > 0.0)
            pos = floor(pos);
        vnoise = pp[VNOISE_W] * g2;
        double cmd = cm[k];
        double e = cmd - pos;
        double ae = fabs(e);
        if (ae > stats[0]) stats[0] = ae;
        stats[1] += e * e;
        stats[2] += 1.0;
        if (k % log_every == 0) {
            log_pos[k / log_every] = pos;
            log_load[k / log_every] = x2 / rpc;
        }
        double kl = gg[2];
        s_sum = pmin(pmax(s_sum + e, -kl), kl);
        double fb = (gg[0] * e + gg[1] * s_sum + gg[4] * (e - e_prev)) / shift_div;
        double u = fb + gg[3] * (cmd - c_prev) / shift_div;
        if (pp[DAC_ROUND] > 0.0) {
            double dm = pp[DAC_MAX];
            u = pmin(pmax(floor(u + 0.5), -dm), dm);
        }
        dac = u;
        if (pp[VIB_LEVEL] > 0.0 && k >= 2) {
            double d2 = fb - 2.0 * fb_prev + fb_pp;
            vib += (d2 * d2 - vib) * pmin(ts / pp[VIB_TAU], 1.0);
        }
        fb_pp = fb_prev;
        fb_prev = fb;
        e_prev = e;
        c_prev = cmd;
        if (trace_every > 0 && k % trace_every == 0) {
            int64_t i = k / trace_every;
            trace[4 * i + 0] = pos;
            trace[4 * i + 1] = u;
            trace[4 * i + 2] = x1 / rpc;
            trace[4 * i + 3] = pp[TAU_CURRENT] > 0.0 ? x4 : tau_cmd;
        }
        if (code == 0) {
            double ratio_pk = pp[TORQUE_PEAK] / pp[TORQUE_RATED];
            if (!(ae <= pp[FE_LIMIT])) {
                code = isfinite(e) ? 1 : 4;
            } else if (fabs(x1) > pp[OVERSPEED_W]) {
                code = 2;
            } else if (heat > pp[OVERLOAD_S] * (ratio_pk * ratio_pk - 1.0)) {
                code = 3;
            } else if (vib > pp[VIB_LEVEL] * pp[VIB_LEVEL] && pp[VIB_LEVEL] > 0.0) {
                code = 5;
            }
        }
        last = k;
        if (code != 0) break;
        if (k > 0) acc = (x1 - w_last) / ts;
        w_last = x1;
        if (pp[RIPPLE_AMP] != 0.0 || pp[COG_AMP] != 0.0) {
            double n_rip = pp[RIPPLE_PER_REV], n_cog = pp[COG_PER_REV], amp = pp[COG_AMP];
            int triple = n_cog == 3.0 * n_rip;
            for (int64_t j = 0; j < n_sub; j++) {
                double t = (double)j * dt;
                double th = x0 + (x1 + 0.5 * acc * t) * t;
                double s1 = fast_sin(n_rip * th);
                s_rip[j] = s1;
                if (amp == 0.0) cog[j] = 0.0;
                else if (triple) cog[j] = amp * s1 * (3.0 - 4.0 * s1 * s1);
                else cog[j] = amp * fast_sin(n_cog * th);
            }
        }
        /* drive and plant: n_sub sub-steps (_substeps) */
        {
            double w_new = dac * w_scale + pp[OFFSET_W] + vnoise;
            double w_old = dac_prev * w_scale + pp[OFFSET_W] + vnoise;
            double tpk = pp[TORQUE_PEAK], kis = pp[KI_SPEED] * dt, kps = pp[KP_SPEED];
            int lag = pp[TAU_CURRENT] > 0.0;
            double rated = pp[TORQUE_RATED], rip = pp[RIPPLE_AMP];
            double fc_pos = pp[FC_POS], fc_neg = pp[FC_NEG], ws = pp[W_STRIBECK];
            double stiction = pp[STICTION_RATIO] - 1.0, delay = pp[DELAY_SUB];
            double tc = 0.0;
            double u2base = ext + screw;
            for (int64_t j = 0; j < n_sub; j++) {
                double w_in = (double)j < delay ? w_old : w_new;
                double err = w_in - x1;
                integ = pmin(pmax(integ + kis * err, -tpk), tpk);
                tc = pmin(pmax(kps * err + integ, -tpk), tpk);
                double tm = lag ? x4 : tc;
                double ratio = tm / rated;
                heat = pmax(heat + dt * (ratio * ratio - 1.0), 0.0);
                double u1 = rip * tm * s_rip[j] + cog[j];
                double u2 = u2base;
                double fc = x3 > 0.0 ? fc_pos : fc_neg;
                if (fc != 0.0) {
                    if (ws > 0.0 && fabs(x3) < 5.0 * ws) {
                        double q = x3 / ws;
                        fc *= 1.0 + stiction * exp(-(q * q));
                    }
                    u2 -= fc * fmul * pmin(pmax(x3 / w_eps, -1.0), 1.0);
                }
                double y0 = (phi[0] * x0 + phi[1] * x1 + phi[2] * x2 + phi[3] * x3
                             + phi[4] * x4 + gam[0] * tc + gam[1] * u1 + gam[2] * u2);
                double y1 = (phi[5] * x0 + phi[6] * x1 + phi[7] * x2 + phi[8] * x3
                             + phi[9] * x4 + gam[3] * tc + gam[4] * u1 + gam[5] * u2);
                double y2 = (phi[10] * x0 + phi[11] * x1 + phi[12] * x2 + phi[13] * x3
                             + phi[14] * x4 + gam[6] * tc + gam[7] * u1 + gam[8] * u2);
                double y3 = (phi[15] * x0 + phi[16] * x1 + phi[17] * x2 + phi[18] * x3
                             + phi[19] * x4 + gam[9] * tc + gam[10] * u1 + gam[11] * u2);
                x4 = (phi[20] * x0 + phi[21] * x1 + phi[22] * x2 + phi[23] * x3
                      + phi[24] * x4 + gam[12] * tc + gam[13] * u1 + gam[14] * u2);
                x0 = y0; x1 = y1; x2 = y2; x3 = y3;
            }
            tau_cmd = tc;
        }
        dac_prev = dac;
        if (!(isfinite(x0) && isfinite(x1))) {
            if (code == 0) code = 4;
        }
        if (code != 0) break;
    }
    *status = code;
    *trip_step = code != 0 ? last : -1;
}

/* A batch of independent single-axis lanes, serially (one core). Arrays as in run_lanes with
 * A = 1: cmd [L, N], params [L, N_PARAMS], gains [L, 5], ext [L], phi [L, 25], gam [L, 15],
 * log_pos/log_load [L, n_log], trace [L, n_trace, 4], stats [L, 3]. */
void axis_run_lanes(
    int64_t n_lanes, int64_t n_max, const double *cmd, const int64_t *n_steps,
    const double *params, const double *gains, const double *ext, const double *phi,
    const double *gam, const int64_t *seeds, double ts, int64_t n_sub, int64_t log_every,
    int64_t trace_every, int64_t n_log, int64_t n_trace, double *log_pos, double *log_load,
    double *trace, double *stats, int64_t *status, int64_t *trip_step)
{
    for (int64_t l = 0; l < n_lanes; l++) {
        run_one(cmd + l * n_max, n_steps[l], params + l * N_PARAMS, gains + l * 5, ext[l],
                phi + l * 25, gam + l * 15, seeds[l], ts, n_sub, log_every, trace_every,
                log_pos + l * n_log, log_load + l * n_log, trace + l * n_trace * 4,
                stats + l * 3, status + l, trip_step + l);
    }
}
