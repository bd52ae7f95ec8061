/* lanecast.hpp: header-only C++ wrapper of lanecast.h (C++11 to C++23).
 *
 *   lanecast::Client client("lanecast");                  // throws lanecast::Error
 *   std::vector<lanecast::Prediction> out = client.predict(groups, std::chrono::milliseconds(50));
 *   for (const lanecast::Prediction &p : out)
 *       if (p.status != LANECAST_STATUS_OK) std::cerr << lanecast::prediction_error(p) << "\n";
 *
 * Client is a move-only RAII handle (one per thread, like the C handle). Every call that can
 * fail throws lanecast::Error, which carries the LANECAST_E_* code and the library's message;
 * try_predict() is the noexcept variant that returns the code. Groups and predictions are
 * passed as lanecast::Span (std::span under C++20), built from a vector, an array or a
 * pointer and a length.
 */
#ifndef LANECAST_HPP
#define LANECAST_HPP

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>
#if __cplusplus >= 202002L
#include <span>
#endif

#include "lanecast.h"

namespace lanecast {

using VehicleGroup = lanecast_vehicle_group;
using VehicleState = lanecast_vehicle_state;
using Prediction = lanecast_prediction;
using DaemonStatus = lanecast_daemon_status;

/* A failed call: code() is one of LANECAST_E_*, what() the library's message. */
class Error : public std::runtime_error {
  public:
    Error(int32_t code, const std::string &message) : std::runtime_error(message), code_(code) {}
    int32_t code() const noexcept { return code_; }
    /* The meaning of the code (lanecast_strerror). */
    const char *meaning() const noexcept { return lanecast_strerror(code_); }

  private:
    int32_t code_;
};

#if __cplusplus >= 202002L
template <class T> using Span = std::span<T>;
#else
/* Contiguous elements: a pointer and a length (std::span from C++20 on). */
template <class T> class Span {
  public:
    Span(T *data, std::size_t size) noexcept : data_(data), size_(size) {}
    template <class U> Span(std::vector<U> &v) noexcept : data_(v.data()), size_(v.size()) {}
    template <class U> Span(const std::vector<U> &v) noexcept : data_(v.data()), size_(v.size()) {}
    template <class U, std::size_t N> Span(std::array<U, N> &a) noexcept : data_(a.data()), size_(N) {}
    template <class U, std::size_t N> Span(const std::array<U, N> &a) noexcept : data_(a.data()), size_(N) {}
    T *data() const noexcept { return data_; }
    std::size_t size() const noexcept { return size_; }
    T *begin() const noexcept { return data_; }
    T *end() const noexcept { return data_ + size_; }
    T &operator[](std::size_t i) const noexcept { return data_[i]; }

  private:
    T *data_;
    std::size_t size_;
};
#endif

namespace detail {
/* The service name as a C string; a name with a NUL byte inside would be cut there. */
inline const char *c_name(const std::string &service) {
    if (service.find('\0') != std::string::npos)
        throw Error(LANECAST_E_ARGUMENT, "service name contains a NUL byte");
    return service.c_str();
}

inline void check(int32_t code) {
    if (code != LANECAST_OK) throw Error(code, lanecast_last_error());
}
inline std::uint64_t nanos(std::chrono::nanoseconds d) noexcept {
    return d.count() < 0 ? 0 : static_cast<std::uint64_t>(d.count());
}
} // namespace detail

/* Why a prediction is not ok ("Ok" when it is). */
inline std::string prediction_error(const Prediction &p) {
    char buf[256];
    std::size_t n = lanecast_prediction_error(&p, buf, sizeof buf);
    if (n < sizeof buf) return std::string(buf, n);
    std::string text(n + 1, '\0');
    lanecast_prediction_error(&p, &text[0], text.size());
    text.resize(n);
    return text;
}

/* The readiness probe; throws Error with LANECAST_E_NO_DAEMON (not served) or
 * LANECAST_E_TIMEOUT (a daemon holds the service but does not answer). */
inline DaemonStatus probe(const std::string &service = "lanecast",
                                  std::chrono::nanoseconds timeout = std::chrono::seconds(2)) {
    DaemonStatus status{};
    detail::check(lanecast_probe(detail::c_name(service), detail::nanos(timeout), &status));
    return status;
}

/* A connection to lanecastd; reconnects by itself after a daemon restart. */
class Client {
  public:
    /* max_groups: most groups per request (0: the library's default, 64). */
    explicit Client(const std::string &service = "lanecast", std::uint32_t max_groups = 0)
        : handle_(lanecast_connect(detail::c_name(service), max_groups)) {
        if (handle_ == nullptr) throw Error(lanecast_last_error_code(), lanecast_last_error());
    }
    ~Client() { lanecast_free(handle_); }
    Client(const Client &) = delete;
    Client &operator=(const Client &) = delete;
    Client(Client &&other) noexcept : handle_(other.handle_) { other.handle_ = nullptr; }
    Client &operator=(Client &&other) noexcept {
        std::swap(handle_, other.handle_);
        return *this;
    }

    /* Predicts groups into out (same length); returns a LANECAST_* code, never throws. Out and
     * groups of different lengths return LANECAST_E_ARGUMENT before the library is called, so
     * lanecast_last_error() is not updated for them. */
    int32_t try_predict(Span<const VehicleGroup> groups, Span<Prediction> out,
                        std::chrono::nanoseconds timeout) noexcept {
        if (out.size() != groups.size()) return LANECAST_E_ARGUMENT;
        return lanecast_predict(handle_, groups.data(), groups.size(), out.data(), detail::nanos(timeout));
    }

    /* Predicts groups into out (same length); throws Error. */
    void predict(Span<const VehicleGroup> groups, Span<Prediction> out, std::chrono::nanoseconds timeout) {
        if (out.size() != groups.size())
            throw Error(LANECAST_E_ARGUMENT, "predict: out must have room for one prediction per group");
        detail::check(try_predict(groups, out, timeout));
    }

    /* Predicts groups; one prediction per group, in order; throws Error. */
    std::vector<Prediction> predict(Span<const VehicleGroup> groups, std::chrono::nanoseconds timeout) {
        std::vector<Prediction> out(groups.size());
        predict(groups, Span<Prediction>(out.data(), out.size()), timeout);
        return out;
    }

    lanecast_client *handle() const noexcept { return handle_; }

  private:
    lanecast_client *handle_;
};

} // namespace lanecast

#endif /* LANECAST_HPP */
