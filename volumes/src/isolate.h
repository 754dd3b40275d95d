// Running a third-party decoder in a child process, so that an assertion or a memory error
// inside it on a corrupt file becomes an InputError instead of ending (or corrupting) incise.
#pragma once

#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace incise::volumes::detail {

/// Runs @p work in a forked child process and returns the bytes it returned.
/// An InputError thrown by @p work is rethrown here with the same message; any other
/// exception becomes a std::runtime_error (an internal error). A child that dies (abort from
/// a library assertion, segfault, heap corruption) or exits without a result becomes an
/// InputError naming @p path and @p decoder, quoting the last line the child wrote to stderr.
/// @param[in] path    the file being read, for the message
/// @param[in] decoder what ran in the child ("GDCM", "OpenVDB"), for the message
/// @param[in] work    the decode; it must not rely on threads started before the call
/// @param[in] timeoutSeconds  the child is killed after this long (a decoder looping on a
///                            damaged file) and the read becomes an InputError; 0: no limit
std::string runIsolated(const std::string& path, const std::string& decoder,
                        const std::function<std::string()>& work, int timeoutSeconds = 0);

/// Appends plain values and strings to a byte string (the child's result) and reads them
/// back in the same order; both sides are the same binary on the same machine.
struct ByteWriter {
  std::string out; ///< the bytes so far
  template <class T> void pod(const T& v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); }
  void str(const std::string& s) {
    pod<std::uint64_t>(s.size());
    out += s;
  }
  void raw(const void* p, std::size_t n) { out.append(static_cast<const char*>(p), n); }
};

/// Reads what a ByteWriter wrote; throws std::runtime_error on a short buffer.
struct ByteReader {
  const std::string& in; ///< the bytes
  std::size_t at = 0;    ///< read position
  void need(std::size_t n) const;
  template <class T> T pod() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, in.data() + at, sizeof v);
    at += sizeof v;
    return v;
  }
  std::string str() {
    const auto n = pod<std::uint64_t>();
    need(n);
    std::string s = in.substr(at, n);
    at += n;
    return s;
  }
  void raw(void* p, std::size_t n) {
    need(n);
    std::memcpy(p, in.data() + at, n);
    at += n;
  }
};

} // namespace incise::volumes::detail
