/* The paper's PID (KP = 7000 A/m, KI = 1000 A/(m s), KD = 800 A s/m) as an agent process.
 *
 * The same law as maglev_gym/agents/pid.py: conditional-integration anti-windup, the output
 * limited to [current_min_a, current_max_a], a non-finite reading clears the integrator and
 * holds the last action. It speaks docs/agent-protocol.md on stdin/stdout:
 *
 *   cc -O2 -std=c99 -ffp-contract=off -o pid agents/c/pid.c -lm
 *   maglev-bench evaluate --agent exec:./pid --scenario nonlinear-step
 *
 * It reads the few numbers it needs from START's JSON with strstr + strtod and declares tier
 * "none": its ACT holds the observation (gap error [mm], gap rate [cm/s], ...) then time_s,
 * measured_gap_m, measured_rate_m_s, current_a. Little-endian hosts only (x86-64, ARM64).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

enum { START = 1, READY = 2, RESET = 3, ACT = 4, ACTION = 5, DIAGNOSTICS = 6, ERROR = 7,
       CLOSE = 8 };
#define MAX_PAYLOAD (1u << 20)

static const double KP = 7000.0, KI = 1000.0, KD = 800.0;
static double dt_s, i_op_a, scale_a, min_a, max_a, gap_scale, rate_scale;
static int n_obs, i_gap, i_rate;
static double integral_m_s, last_action;
static long steps, saturated, held, bad;

static int read_all(void *buf, size_t n) {
    char *p = buf;
    while (n) {
        ssize_t k = read(0, p, n);
        if (k <= 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

static void write_all(const void *buf, size_t n) {
    const char *p = buf;
    while (n) {
        ssize_t k = write(1, p, n);
        if (k <= 0) exit(1);
        p += k;
        n -= (size_t)k;
    }
}

static void send_frame(uint8_t type, const void *payload, uint32_t n) {
    unsigned char header[5];
    memcpy(header, &n, 4); /* little-endian host */
    header[4] = type;
    write_all(header, 5);
    if (n) write_all(payload, n);
}

static double number(const char *json, const char *key) {
    char quoted[64];
    snprintf(quoted, sizeof quoted, "\"%s\":", key);
    const char *at = strstr(json, quoted);
    if (!at) {
        char msg[128];
        int n = snprintf(msg, sizeof msg, "START has no %s", key);
        send_frame(ERROR, msg, (uint32_t)n);
        exit(2);
    }
    return strtod(at + strlen(quoted), NULL);
}

/* The position of "name" in START's observation names (the list after "names": [). */
static int field_index(const char *json, const char *name) {
    const char *list = strstr(json, "\"names\":");
    const char *end = list ? strchr(list, ']') : NULL;
    char quoted[64];
    snprintf(quoted, sizeof quoted, "\"%s\"", name);
    const char *at = list ? strstr(list, quoted) : NULL;
    if (!at || at > end) return -1;
    int index = 0;
    for (const char *p = list + 8; p < at; p++) index += (*p == ',');
    return index;
}

static int count_fields(const char *json) {
    const char *list = strstr(json, "\"names\":");
    const char *end = list ? strchr(list, ']') : NULL;
    if (!list || !end) return 0;
    int n = 1;
    for (const char *p = list; p < end; p++) n += (*p == ',');
    return n;
}

static double clip(double du_a) {
    double lo = min_a - i_op_a, hi = max_a - i_op_a;
    return du_a < lo ? lo : (du_a > hi ? hi : du_a);
}

static double act(double e, double rate) {
    if (!isfinite(e) || !isfinite(rate)) {
        bad++;
        integral_m_s = 0.0;
        return last_action;
    }
    double pd = KP * e + KD * rate;
    double candidate = integral_m_s + e * dt_s;
    double du = pd + KI * candidate;
    double limited = clip(du);
    if (limited != du) saturated++;
    if (limited != du && (du - limited) * e > 0) { /* conditional integration */
        held++;
        du = pd + KI * integral_m_s;
    } else {
        integral_m_s = candidate;
    }
    steps++;
    double a = clip(du) * (1.0 / scale_a);
    a = a < -1.0 ? -1.0 : (a > 1.0 ? 1.0 : a);
    last_action = (double)(float)a; /* the Python agent returns float32 */
    return last_action;
}

int main(void) {
    static char payload[MAX_PAYLOAD + 1];
    for (;;) {
        unsigned char header[5];
        uint32_t n;
        if (read_all(header, 5)) return 0;
        memcpy(&n, header, 4);
        if (n > MAX_PAYLOAD || read_all(payload, n)) return 1;
        payload[n] = 0;
        switch (header[4]) {
        case START:
            dt_s = number(payload, "dt_s");
            i_op_a = number(payload, "operating_current_a");
            scale_a = number(payload, "action_scale_a");
            min_a = number(payload, "current_min_a");
            max_a = number(payload, "current_max_a");
            n_obs = count_fields(payload);
            i_gap = field_index(payload, "gap_error");
            i_rate = field_index(payload, "gap_rate");
            gap_scale = 1e-3;  /* gap_error is in mm */
            rate_scale = 1e-2; /* gap_rate is in cm/s */
            if (i_gap < 0 || i_rate < 0) {
                send_frame(ERROR, "no gap_error/gap_rate in the observation", 40);
                return 2;
            }
            {
                const char *ready = "{\"information\": \"none\", \"name\": \"c-pid\"}";
                send_frame(READY, ready, (uint32_t)strlen(ready));
            }
            break;
        case RESET:
            integral_m_s = 0.0;
            last_action = 0.0;
            steps = saturated = held = bad = 0;
            break;
        case ACT: {
            double v[16];
            if (n != 8u * (uint32_t)(n_obs + 4) || n_obs + 4 > 16) return 1;
            memcpy(v, payload, n);
            float gap = (float)v[i_gap], rate = (float)v[i_rate];
            double a = act((double)gap * gap_scale, (double)rate * rate_scale);
            send_frame(ACTION, &a, 8);
            break;
        }
        case DIAGNOSTICS: {
            char json[256];
            int k = snprintf(json, sizeof json,
                             "{\"steps\": %ld, \"saturated_steps\": %ld, "
                             "\"integrator_held_steps\": %ld, \"bad_observations\": %ld}",
                             steps, saturated, held, bad);
            send_frame(DIAGNOSTICS, json, (uint32_t)k);
            break;
        }
        case CLOSE:
            return 0;
        default:
            return 1;
        }
    }
}
