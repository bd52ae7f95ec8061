/* C client of the installed library: argv[1] is a service lanecastd serves. Checks the
 * layouts, the readiness probe, one prediction, a rejected (NaN) group with its message, and
 * the errors of a service nobody serves. Prints one line per check; exit 0 when all pass. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lanecast.h"

static int failures = 0;

static void check(int ok, const char *what) {
    printf("%s %s\n", ok ? "ok  " : "FAIL", what);
    if (!ok) failures++;
}

/* A target with a preceding car, 16 steps at 5 Hz, everyone at 28 m/s. */
static void fill_group(lanecast_vehicle_group *g, uint64_t sequence) {
    int k, slot;
    memset(g, 0, sizeof *g);
    g->stream_id = 42;
    g->target_id = 1;
    g->sequence = sequence;
    g->sample_period_ns = 200000000ull;
    g->n_steps = 16;
    g->node_ids[0] = 1;
    g->node_ids[2] = 2;
    for (k = 0; k < 16; k++) {
        g->timestamps_ns[k] = 1000000000ull + (uint64_t)k * 200000000ull;
        for (slot = 0; slot <= 2; slot += 2) {
            lanecast_vehicle_state *s = &g->states[k][slot];
            s->position[0] = 100.0f + (slot ? 30.0f : 0.0f) + 28.0f * 0.2f * (float)k;
            s->velocity[0] = 28.0f;
            s->length = 4.6f;
            s->width = 1.8f;
            s->vehicle_class = LANECAST_CAR;
            s->flags = LANECAST_STATE_PRESENT;
        }
    }
}

int main(int argc, char **argv) {
    const char *service = argc > 1 ? argv[1] : "lanecast";
    lanecast_daemon_status status;
    lanecast_vehicle_group *groups = calloc(2, sizeof *groups);
    lanecast_prediction *out = calloc(2, sizeof *out);
    lanecast_client *client;
    char message[200];
    int32_t rc;
    size_t n;

    check(lanecast_sizeof_vehicle_group() == sizeof(lanecast_vehicle_group) &&
              lanecast_sizeof_prediction() == sizeof(lanecast_prediction) &&
              lanecast_sizeof_daemon_status() == sizeof(lanecast_daemon_status),
          "header layouts match the library");

    rc = lanecast_probe(service, 5000000000ull, &status);
    check(rc == LANECAST_OK && status.protocol_version == LANECAST_PROTOCOL_VERSION && status.model_version != 0,
          "lanecast_probe: ready, same protocol, a model loaded");
    check(status.reloads == 0 && status.reload_failures == 0 && status.last_reload_error[0] == '\0',
          "lanecast_probe: no reload yet, no reload error");

    client = lanecast_connect(service, 4);
    check(client != NULL, "lanecast_connect");
    if (client == NULL) {
        fprintf(stderr, "connect: %s\n", lanecast_last_error());
        return 1;
    }
    fill_group(&groups[0], 7);
    fill_group(&groups[1], 8);
    groups[1].states[5][2].velocity[0] = NAN;
    rc = lanecast_predict(client, groups, 2, out, 5000000000ull);
    check(rc == LANECAST_OK, "lanecast_predict of two groups");
    if (rc != LANECAST_OK) fprintf(stderr, "predict (%d): %s\n", rc, lanecast_last_error());
    check(out[0].status == LANECAST_STATUS_OK && out[0].stream_id == 42 && out[0].sequence == 7 &&
              out[0].n_steps == 25 && isfinite(out[0].fused[24].mu[0]) && out[0].fused[24].mu[0] > 50.0f,
          "first group predicted: 25 steps, moving forward");
    n = lanecast_prediction_error(&out[0], message, sizeof message);
    check(n == 2 && strcmp(message, "Ok") == 0, "lanecast_prediction_error of an ok prediction");
    n = lanecast_prediction_error(&out[1], message, sizeof message);
    check(out[1].status == LANECAST_STATUS_INVALID && out[1].error_code == LANECAST_INVALID_NON_FINITE &&
              out[1].error_detail[0] == 5 && out[1].error_detail[1] == 2,
          "NaN group rejected as LANECAST_INVALID_NON_FINITE at step 5, node 2");
    printf("     message: %s\n", message);
    check(n == strlen(message) && strstr(message, "non-finite number at step 5, node 2") != NULL,
          "lanecast_prediction_error names step and node");
    n = lanecast_prediction_error(&out[1], message, 8);
    check(n > 8 && strlen(message) == 7, "a short buffer is cut and NUL-terminated");
    lanecast_free(client);

    client = lanecast_connect("lanecast-c-test-nobody-serves-this", 0);
    check(client == NULL && lanecast_last_error_code() == LANECAST_E_NO_DAEMON &&
              strstr(lanecast_last_error(), "no lanecastd serves 'lanecast-c-test-nobody-serves-this'") != NULL,
          "connect to an unserved name: NULL, LANECAST_E_NO_DAEMON, a message naming it");
    printf("     message: %s\n", lanecast_last_error());
    rc = lanecast_probe("lanecast-c-test-nobody-serves-this", 100000000ull, &status);
    check(rc == LANECAST_E_NO_DAEMON, "lanecast_probe of an unserved name: LANECAST_E_NO_DAEMON");
    check(strstr(lanecast_strerror(LANECAST_E_TIMEOUT), "did not answer") != NULL &&
              strstr(lanecast_strerror(LANECAST_E_INTERRUPTED), "signal interrupted") != NULL &&
              strcmp(lanecast_strerror(12345), "unknown lanecast return code") == 0,
          "lanecast_strerror");
    check(lanecast_predict(NULL, groups, 1, out, 0) == LANECAST_E_ARGUMENT, "NULL client: LANECAST_E_ARGUMENT");
    check(lanecast_connect("", 0) == NULL && lanecast_last_error_code() == LANECAST_E_ARGUMENT &&
              strstr(lanecast_last_error(), "service name is empty") != NULL,
          "an empty service name: LANECAST_E_ARGUMENT");
    check(lanecast_connect(service, 100000) == NULL && lanecast_last_error_code() == LANECAST_E_ARGUMENT &&
              strstr(lanecast_last_error(), "max groups per request 100000") != NULL,
          "max_groups past what any daemon serves: LANECAST_E_ARGUMENT, named");
    strcpy(message, "stale");
    n = lanecast_prediction_error(NULL, message, sizeof message);
    check(n == 0 && message[0] == '\0' && lanecast_last_error_code() == LANECAST_E_ARGUMENT,
          "lanecast_prediction_error of NULL: an empty message and LANECAST_E_ARGUMENT");

    free(groups);
    free(out);
    if (failures) printf("%d C checks failed\n", failures);
    return failures == 0 ? 0 : 1;
}
