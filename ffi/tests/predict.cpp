// C++ client of the installed library through lanecast.hpp (C++11 and later): argv[1] is a
// service lanecastd serves. Exit 0 when every check passes.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "lanecast.hpp"

namespace {

int failures = 0;

void check(bool ok, const std::string &what) {
    std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
    if (!ok) failures++;
}

lanecast::VehicleGroup group(std::uint64_t sequence) {
    lanecast::VehicleGroup g{};
    g.stream_id = 42;
    g.target_id = 1;
    g.sequence = sequence;
    g.sample_period_ns = 200000000ull;
    g.n_steps = 16;
    g.node_ids[0] = 1;
    g.node_ids[2] = 2;
    for (int k = 0; k < 16; k++) {
        g.timestamps_ns[k] = 1000000000ull + static_cast<std::uint64_t>(k) * 200000000ull;
        for (int slot = 0; slot <= 2; slot += 2) {
            lanecast::VehicleState &s = g.states[k][slot];
            s.position[0] = 100.0f + (slot ? 30.0f : 0.0f) + 28.0f * 0.2f * static_cast<float>(k);
            s.velocity[0] = 28.0f;
            s.length = 4.6f;
            s.width = 1.8f;
            s.vehicle_class = LANECAST_CAR;
            s.flags = LANECAST_STATE_PRESENT;
        }
    }
    return g;
}

} // namespace

int main(int argc, char **argv) {
    const std::string service = argc > 1 ? argv[1] : "lanecast";
    const std::chrono::seconds timeout(5);

    lanecast::DaemonStatus status = lanecast::probe(service, timeout);
    check(status.protocol_version == LANECAST_PROTOCOL_VERSION && status.model_version != 0,
          "probe: ready with a model");

    lanecast::Client client(service, 8);
    std::vector<lanecast::VehicleGroup> groups;
    groups.push_back(group(1));
    groups.push_back(group(2));
    groups.push_back(group(3));
    groups[2].n_steps = 4; // too short a history for the model
    std::vector<lanecast::Prediction> out = client.predict(groups, timeout);
    check(out.size() == 3, "predict over a vector: one prediction per group");
    check(out[0].status == LANECAST_STATUS_OK && out[1].status == LANECAST_STATUS_OK && out[1].sequence == 2 &&
              std::isfinite(out[0].fused[24].mu[0]),
          "both full groups predicted, in order");
    const std::string why = lanecast::prediction_error(out[2]);
    std::printf("     message: %s\n", why.c_str());
    check(out[2].status == LANECAST_STATUS_INVALID && why == "invalid: history has 4 steps, the model needs 16",
          "short history rejected with its reason");

    // Spans over part of an array, without allocation.
    std::vector<lanecast::Prediction> two(2);
    client.predict(lanecast::Span<const lanecast::VehicleGroup>(groups.data(), 2),
                   lanecast::Span<lanecast::Prediction>(two.data(), two.size()), timeout);
    check(two[1].status == LANECAST_STATUS_OK && two[1].sequence == 2, "predict into a span");
    check(client.try_predict(lanecast::Span<const lanecast::VehicleGroup>(groups.data(), 2),
                             lanecast::Span<lanecast::Prediction>(two.data(), 1), timeout) == LANECAST_E_ARGUMENT,
          "try_predict with too small an output: LANECAST_E_ARGUMENT, no throw");

    lanecast::Client moved(std::move(client));
    check(moved.handle() != nullptr && client.handle() == nullptr, "Client moves its handle");

    try {
        lanecast::Client nobody("lanecast-cpp-test-nobody-serves-this");
        check(false, "connecting to an unserved name throws");
    } catch (const lanecast::Error &e) {
        std::printf("     message: %s\n", e.what());
        check(e.code() == LANECAST_E_NO_DAEMON && std::strstr(e.what(), "no lanecastd serves") != nullptr,
              "connecting to an unserved name throws Error(LANECAST_E_NO_DAEMON)");
    }
    try {
        lanecast::probe("lanecast-cpp-test-nobody-serves-this", std::chrono::milliseconds(100));
        check(false, "probe of an unserved name throws");
    } catch (const lanecast::Error &e) {
        check(e.code() == LANECAST_E_NO_DAEMON && std::string(e.meaning()).find("no lanecastd") == 0,
              "probe of an unserved name throws Error(LANECAST_E_NO_DAEMON)");
    }
    try {
        lanecast::Client cut(std::string("lanecast-cpp-test\0junk", 22));
        check(false, "a service name with a NUL byte throws");
    } catch (const lanecast::Error &e) {
        check(e.code() == LANECAST_E_ARGUMENT, "a service name with a NUL byte throws Error(LANECAST_E_ARGUMENT)");
    }
    if (failures) std::printf("%d C++ checks failed\n", failures);
    return failures == 0 ? 0 : 1;
}
