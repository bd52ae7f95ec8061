/* lanecast.h: C ABI of lanecast-client (hand-written; mirrors lanecast-schema's #[repr(C)]
 * wire types, protocol version 4). Valid C99, C11 and later, and C++11 to C++23.
 *
 * Link: `pkg-config --cflags --libs lanecast` or CMake `find_package(lanecast)` with the
 * targets lanecast::lanecast (liblanecast.so) and lanecast::lanecast_static (liblanecast.a,
 * which also needs -lpthread -ldl -lm); both are laid out by ffi/install.sh. C++ users can
 * include lanecast.hpp instead (RAII client, exceptions, spans).
 *
 * Threads: a lanecast_client belongs to the thread that connected it (iceoryx2 ports are not
 * thread-safe); use one client per thread. Error messages are per thread.
 *
 * iceoryx2 logs nothing on stderr unless IOX2_LOG_LEVEL is set (Warn, Info, Debug, ...).
 *
 * Frame: metres and m/s, x along the driving direction, y lateral positive to the left.
 * Slot order of the 9 nodes: 0 target, 1 left-preceding, 2 preceding, 3 right-preceding,
 * 4 left, 5 right, 6 left-following, 7 following, 8 right-following.
 * Predictions come back in the target-at-T frame (origin at the target's last position).
 */
#ifndef LANECAST_H
#define LANECAST_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__cplusplus)
#define LANECAST_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#elif defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L
#define LANECAST_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#else /* C99: a negative array size fails the build */
#define LANECAST_CAT2_(a, b) a##b
#define LANECAST_CAT_(a, b) LANECAST_CAT2_(a, b)
#define LANECAST_STATIC_ASSERT(cond, msg) \
    typedef char LANECAST_CAT_(lanecast_static_assert_, __LINE__)[(cond) ? 1 : -1]
#endif

#define LANECAST_PROTOCOL_VERSION 4
#define LANECAST_T_MAX 32
#define LANECAST_F_MAX 50
#define LANECAST_N_NODES 9
#define LANECAST_N_MODES 9

#define LANECAST_STATE_PRESENT 1u
#define LANECAST_STATE_HAS_ACCELERATION 2u

enum lanecast_vehicle_class { LANECAST_CAR = 0, LANECAST_TRUCK = 1, LANECAST_MOTORCYCLE = 2 };

/* Per-group status of a prediction (lanecast_prediction.status); lanecast_prediction_error()
 * turns any of them, with the validation error of an invalid group, into a message. */
enum lanecast_status {
    LANECAST_STATUS_OK = 0,
    LANECAST_STATUS_INVALID = 1,           /* error_code (table below), error_detail, error_value */
    LANECAST_STATUS_DEADLINE_EXCEEDED = 2,
    LANECAST_STATUS_OVERLOADED = 3,
    LANECAST_STATUS_MODEL_NOT_READY = 4,
    LANECAST_STATUS_INTERNAL = 5
};

/* Validation error codes of an invalid group (lanecast_prediction.error_code) and what
 * error_detail[0..2] and error_value hold. */
enum lanecast_validation_error {
    LANECAST_INVALID_TOO_MANY_STEPS = 1,    /* [n_steps, capacity] */
    LANECAST_INVALID_HISTORY_TOO_SHORT = 2, /* [have, need] */
    LANECAST_INVALID_SAMPLE_PERIOD = 3,     /* [got_us, want_us] */
    LANECAST_INVALID_TIMESTAMPS = 4,        /* [step]: timestamp does not increase */
    LANECAST_INVALID_NON_FINITE = 5,        /* [step, node]: NaN or infinity */
    LANECAST_INVALID_CLASS = 6,             /* [step, node, class] */
    LANECAST_INVALID_DIMENSIONS = 7,        /* [step, node]: length or width not positive */
    LANECAST_INVALID_TOO_FAST = 8,          /* [step, node], value = speed in m/s */
    LANECAST_INVALID_NO_TARGET = 9,         /* no target at the current step */
    LANECAST_INVALID_TARGET_MISSING = 10,   /* [step] */
    LANECAST_INVALID_TOO_FAR = 11,          /* [step, node], value = distance in m */
    LANECAST_INVALID_OVERRIDE_LENGTH = 12,  /* [got, want] */
    LANECAST_INVALID_OVERRIDE = 13,         /* [step]: not a probability distribution */
    LANECAST_INVALID_TARGET_MOVED = 14      /* [step], value = distance in m from the target now */
};

/* Return codes of every function returning int32_t; lanecast_strerror(code) says the same,
 * lanecast_last_error() gives the full message of the last failure on this thread. */
#define LANECAST_OK 0
#define LANECAST_E_ARGUMENT (-1)  /* null pointer, no or too many groups, bad service name */
#define LANECAST_E_NO_DAEMON (-2) /* no lanecastd serves the service */
#define LANECAST_E_TIMEOUT (-3)   /* lanecastd is there but did not answer in time */
#define LANECAST_E_LIMIT (-4)     /* a client or daemon limit was reached */
#define LANECAST_E_REJECTED (-5)  /* the whole request was rejected (protocol, size) */
#define LANECAST_E_TRANSPORT (-6) /* iceoryx2 transport error */
#define LANECAST_E_INTERNAL (-7)  /* a bug in liblanecast */
#define LANECAST_E_INTERRUPTED (-8) /* a signal interrupted the wait (EINTR); the request was dropped */

typedef struct lanecast_vehicle_state {
    float position[2];
    float velocity[2];
    float acceleration[2];
    float length;
    float width;
    uint8_t vehicle_class; /* enum lanecast_vehicle_class */
    uint8_t flags;         /* LANECAST_STATE_* */
    uint8_t reserved[2];
} lanecast_vehicle_state;

typedef struct lanecast_intention_override {
    uint32_t n_steps; /* 0: no override */
    uint32_t reserved;
    float lateral[LANECAST_F_MAX][3];
    float longitudinal[LANECAST_F_MAX][3];
} lanecast_intention_override;

typedef struct lanecast_vehicle_group {
    uint64_t stream_id;
    uint64_t target_id;
    uint64_t sequence;
    uint64_t sample_period_ns;
    uint64_t node_ids[LANECAST_N_NODES];
    uint64_t timestamps_ns[LANECAST_T_MAX];
    uint32_t n_steps;
    uint32_t reserved;
    lanecast_vehicle_state states[LANECAST_T_MAX][LANECAST_N_NODES]; /* oldest first */
    lanecast_intention_override intention_override;
} lanecast_vehicle_group;

typedef struct lanecast_gaussian2 {
    float mu[2];
    float sigma[2];
    float rho;
} lanecast_gaussian2;

typedef struct lanecast_mode_trajectory {
    uint8_t lateral;
    uint8_t longitudinal;
    uint8_t reserved[2];
    float probability;
    lanecast_gaussian2 trajectory[LANECAST_F_MAX];
} lanecast_mode_trajectory;

typedef struct lanecast_timing {
    uint64_t queue_ns;
    uint64_t compute_ns;
    uint64_t total_ns;
    uint32_t batch_groups;
    uint32_t reserved;
} lanecast_timing;

typedef struct lanecast_prediction {
    uint64_t stream_id;
    uint64_t target_id;
    uint64_t sequence;
    uint64_t model_version;
    lanecast_timing timing;
    uint32_t status; /* enum lanecast_status */
    uint32_t error_code;
    uint32_t error_detail[3];
    float error_value;
    uint32_t n_steps;
    float sample_period_s;
    float lateral[LANECAST_F_MAX][3];
    float longitudinal[LANECAST_F_MAX][3];
    lanecast_gaussian2 fused[LANECAST_F_MAX];
    lanecast_mode_trajectory modes[LANECAST_N_MODES]; /* index 3 * lateral + longitudinal */
    float interaction_history[LANECAST_N_NODES];
    float interaction_future[LANECAST_N_NODES];
} lanecast_prediction;

/* The daemon's status record (lanecast_probe()). */
typedef struct lanecast_daemon_status {
    uint32_t protocol_version;
    uint32_t wait_strategy; /* 0 spin, 1 block, 2 hybrid */
    uint64_t model_version;
    uint64_t config_hash;
    uint64_t pid;
    uint64_t uptime_ns;
    uint64_t requests;
    uint64_t groups;
    uint64_t groups_by_status[6];  /* indexed by enum lanecast_status */
    uint64_t requests_rejected[4]; /* 1 protocol mismatch, 2 too many groups, 3 malformed */
    uint64_t responses_lost;
    uint64_t batches;
    uint64_t latency_p50_ns; /* receive to response sent, recent window */
    uint64_t latency_p99_ns;
    uint64_t latency_max_ns;
    uint64_t compute_p50_ns; /* forward pass per batch, recent window */
    uint64_t compute_p99_ns;
    uint32_t max_batch;
    uint32_t max_clients;
    uint32_t max_groups_per_request;
    uint32_t connected_clients;
    uint64_t reloads;         /* weights reloads swapped in (SIGHUP, `lanecast reload`) */
    uint64_t reload_failures; /* reloads refused: the old model kept serving */
    char last_reload_error[256]; /* NUL-terminated UTF-8; empty when the last reload succeeded */
    uint64_t overload_episodes;     /* times the daemon entered sustained overload */
    uint32_t offered_load_permille; /* offered load, 1000 = what the engine computes */
    uint32_t overloaded;            /* 1 while in sustained overload */
} lanecast_daemon_status;

/* Layout pins: the same numbers as the Rust types (checked again at run time through
 * lanecast_sizeof_*). */
LANECAST_STATIC_ASSERT(sizeof(lanecast_vehicle_state) == 36, "VehicleState layout");
LANECAST_STATIC_ASSERT(sizeof(lanecast_intention_override) == 1208, "IntentionOverride layout");
LANECAST_STATIC_ASSERT(sizeof(lanecast_vehicle_group) == 11944, "VehicleGroup layout");
LANECAST_STATIC_ASSERT(offsetof(lanecast_vehicle_group, states) == 368, "VehicleGroup.states offset");
LANECAST_STATIC_ASSERT(sizeof(lanecast_gaussian2) == 20, "Gaussian2 layout");
LANECAST_STATIC_ASSERT(sizeof(lanecast_mode_trajectory) == 1008, "ModeTrajectory layout");
LANECAST_STATIC_ASSERT(sizeof(lanecast_prediction) == 11440, "Prediction layout");
LANECAST_STATIC_ASSERT(offsetof(lanecast_prediction, lateral) == 96, "Prediction.lateral offset");
LANECAST_STATIC_ASSERT(offsetof(lanecast_prediction, modes) == 2296, "Prediction.modes offset");
LANECAST_STATIC_ASSERT(sizeof(lanecast_daemon_status) == 496, "DaemonStatus layout");
LANECAST_STATIC_ASSERT(offsetof(lanecast_daemon_status, latency_p50_ns) == 152, "DaemonStatus.latency offset");
LANECAST_STATIC_ASSERT(offsetof(lanecast_daemon_status, last_reload_error) == 224, "DaemonStatus.last_reload_error offset");
LANECAST_STATIC_ASSERT(offsetof(lanecast_daemon_status, overload_episodes) == 480, "DaemonStatus.overload_episodes offset");

typedef struct lanecast_client lanecast_client;

/* Connects to the daemon serving `service` (NULL: "lanecast"; an empty name is
 * LANECAST_E_ARGUMENT); max_groups bounds the groups per request (0: 64; above 65535, which no
 * daemon serves, LANECAST_E_ARGUMENT). NULL on failure: see lanecast_last_error(). */
lanecast_client *lanecast_connect(const char *service, uint32_t max_groups);

/* Sends n groups and waits up to timeout_ns; copies n predictions to out. Reconnects by itself
 * after a daemon restart. Returns LANECAST_OK or a negative LANECAST_E_* code. */
int32_t lanecast_predict(lanecast_client *client, const lanecast_vehicle_group *groups, size_t n,
                         lanecast_prediction *out, uint64_t timeout_ns);

/* Disconnects and frees a client (NULL is ignored). Once per client, on its own thread. */
void lanecast_free(lanecast_client *client);

/* The readiness probe: waits up to timeout_ns for a status record of the daemon serving
 * `service` (NULL: "lanecast") and copies it to *out. LANECAST_OK: ready;
 * LANECAST_E_NO_DAEMON: not served; LANECAST_E_TIMEOUT: a daemon holds the service but does
 * not answer (hung or stopped). The daemon publishes twice a second: give it 1 s or more. */
int32_t lanecast_probe(const char *service, uint64_t timeout_ns, lanecast_daemon_status *out);

/* Message of the last failure on this thread; never NULL. It stays valid until the next
 * failing call on this thread: copy it to keep it. */
const char *lanecast_last_error(void);

/* LANECAST_E_* code of the last failure on this thread (for lanecast_connect's NULL). */
int32_t lanecast_last_error_code(void);

/* What a LANECAST_* return code means; never NULL, a static string. */
const char *lanecast_strerror(int32_t code);

/* Why a prediction is not ok ("Ok" when it is; "invalid: non-finite number at step 3, node 0"
 * for an invalid group), written NUL-terminated into buf (len bytes). Returns the message
 * length like snprintf: a result >= len means the message was cut. A NULL p writes "" and
 * returns 0, with LANECAST_E_ARGUMENT as the last error. */
size_t lanecast_prediction_error(const lanecast_prediction *p, char *buf, size_t len);

size_t lanecast_sizeof_vehicle_group(void);
size_t lanecast_sizeof_prediction(void);
size_t lanecast_sizeof_daemon_status(void);

#ifdef __cplusplus
}
#endif

#endif /* LANECAST_H */
