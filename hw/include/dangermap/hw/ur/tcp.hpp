#pragma once
/// @file
/// Minimal TCP sockets for the UR interfaces and the loopback controller: connect with a
/// time-out, reads that wait at most a given time, complete and non-blocking writes, and a
/// listener that can bind port 0 (an ephemeral port). POSIX only.
///
/// Thread-safety: one thread reads and one writes a socket at a time; `shutdown()` may be
/// called from any thread to wake a blocked reader; destruction/`close()` by the owner only.

#include <cstddef>
#include <cstdint>
#include <string>

namespace dangermap::hw::ur {

enum class IoStatus { kData, kTimeout, kClosed, kError };

/// Result of a read: bytes read for kData; a message for kError.
struct IoResult {
  IoStatus status = IoStatus::kTimeout;
  std::size_t bytes = 0;
  std::string error;
};

/// A connected TCP socket (move-only, closes on destruction). Writes never raise SIGPIPE.
class TcpSocket {
 public:
  TcpSocket() = default;
  explicit TcpSocket(int fd) noexcept : fd_(fd) {}
  ~TcpSocket() { close(); }
  TcpSocket(TcpSocket&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  TcpSocket& operator=(TcpSocket&& o) noexcept;
  TcpSocket(const TcpSocket&) = delete;
  TcpSocket& operator=(const TcpSocket&) = delete;

  /// Connects to host:port (IPv4 address or name) within `timeout_s`; an invalid socket and
  /// `error` set on failure. TCP_NODELAY is set.
  static TcpSocket connect(const std::string& host, std::uint16_t port, double timeout_s,
                           std::string& error);

  bool valid() const noexcept { return fd_ >= 0; }
  int fd() const noexcept { return fd_; }

  /// Waits up to `timeout_s` for data and reads at most `n` bytes.
  IoResult readSome(std::uint8_t* buf, std::size_t n, double timeout_s) noexcept;
  /// Writes all `n` bytes, waiting at most `timeout_s` in total; false with `error` set.
  bool writeAll(const void* data, std::size_t n, double timeout_s, std::string& error) noexcept;
  /// Writes what the kernel accepts now; bytes written, or -1 on a broken connection.
  long trySend(const void* data, std::size_t n) noexcept;
  /// Shuts both directions down (wakes readers; the peer sees EOF).
  void shutdown() noexcept;
  void close() noexcept;

 private:
  int fd_ = -1;
};

/// A listening socket on address:port (port 0 → an ephemeral port, see `port()`).
class TcpListener {
 public:
  /// Binds and listens; throws dangermap::Error naming address and port on failure.
  TcpListener(const std::string& address, std::uint16_t port);
  ~TcpListener();
  TcpListener(const TcpListener&) = delete;
  TcpListener& operator=(const TcpListener&) = delete;

  std::uint16_t port() const noexcept { return port_; }
  /// Waits up to `timeout_s` for a connection; invalid socket on time-out.
  TcpSocket accept(double timeout_s) noexcept;

 private:
  int fd_ = -1;
  std::uint16_t port_ = 0;
};

}  // namespace dangermap::hw::ur
