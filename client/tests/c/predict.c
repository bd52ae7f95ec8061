/* Tiny C client: connects to the daemon named in argv[1], predicts one group, prints it. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lanecast.h"

int main(int argc, char **argv) {
    if (lanecast_sizeof_vehicle_group() != sizeof(lanecast_vehicle_group) ||
        lanecast_sizeof_prediction() != sizeof(lanecast_prediction)) {
        fprintf(stderr, "layout mismatch between lanecast.h and the library\n");
        return 2;
    }
    lanecast_client *client = lanecast_connect(argc > 1 ? argv[1] : NULL, 4);
    if (!client) {
        fprintf(stderr, "connect failed: %s\n", lanecast_last_error());
        return 3;
    }
    lanecast_vehicle_group *g = calloc(1, sizeof *g);
    lanecast_prediction *p = calloc(1, sizeof *p);
    g->stream_id = 42;
    g->target_id = 1;
    g->sequence = 7;
    g->sample_period_ns = 200000000ull;
    g->n_steps = 16;
    g->node_ids[0] = 1;
    g->node_ids[2] = 2;
    for (int k = 0; k < 16; k++) {
        g->timestamps_ns[k] = 1000000000ull + (uint64_t)k * 200000000ull;
        for (int slot = 0; slot <= 2; slot += 2) {
            lanecast_vehicle_state *s = &g->states[k][slot];
            s->position[0] = 100.0f + (slot ? 30.0f : 0.0f) + 28.0f * 0.2f * (float)k;
            s->velocity[0] = 28.0f;
            s->length = 4.6f;
            s->width = 1.8f;
            s->vehicle_class = LANECAST_CAR;
            s->flags = LANECAST_STATE_PRESENT;
        }
    }
    int rc = -99;
    for (int attempt = 0; attempt < 100 && rc != LANECAST_OK; attempt++) {
        rc = lanecast_predict(client, g, 1, p, 5000000000ull);
    }
    if (rc != LANECAST_OK) {
        fprintf(stderr, "predict failed (%d): %s\n", rc, lanecast_last_error());
        return 4;
    }
    printf("status %u stream %llu seq %llu steps %u end (%.2f, %.2f)\n", p->status,
           (unsigned long long)p->stream_id, (unsigned long long)p->sequence, p->n_steps,
           p->fused[p->n_steps - 1].mu[0], p->fused[p->n_steps - 1].mu[1]);
    int ok = p->status == LANECAST_STATUS_OK && p->stream_id == 42 && p->sequence == 7;
    lanecast_free(client);
    free(g);
    free(p);
    return ok ? 0 : 5;
}
