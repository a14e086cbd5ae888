#include "dangermap/hw/ur/tcp.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>

#include "dangermap/error.hpp"

namespace dangermap::hw::ur {
namespace {

int toMs(double s) { return s <= 0 ? 0 : static_cast<int>(std::ceil(std::min(s, 3600.0) * 1e3)); }

double nowS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

TcpSocket& TcpSocket::operator=(TcpSocket&& o) noexcept {
  if (this != &o) {
    close();
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

TcpSocket TcpSocket::connect(const std::string& host, std::uint16_t port, double timeout_s,
                             std::string& error) {
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const int rc = ::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res);
  if (rc != 0 || !res) {
    error = "cannot resolve '" + host + "': " + ::gai_strerror(rc);
    return TcpSocket();
  }
  TcpSocket s(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0));
  if (!s.valid()) {
    ::freeaddrinfo(res);
    error = std::string("socket: ") + std::strerror(errno);
    return TcpSocket();
  }
  const int flags = ::fcntl(s.fd_, F_GETFL, 0);
  ::fcntl(s.fd_, F_SETFL, flags | O_NONBLOCK);
  int r = ::connect(s.fd_, res->ai_addr, res->ai_addrlen);
  ::freeaddrinfo(res);
  if (r != 0 && errno == EINPROGRESS) {
    pollfd p{s.fd_, POLLOUT, 0};
    r = ::poll(&p, 1, toMs(timeout_s));
    if (r == 0) {
      error = "connect to " + host + ":" + std::to_string(port) + " timed out";
      return TcpSocket();
    }
    int so_error = 0;
    socklen_t len = sizeof so_error;
    ::getsockopt(s.fd_, SOL_SOCKET, SO_ERROR, &so_error, &len);
    r = so_error == 0 ? 0 : -1;
    errno = so_error;
  }
  if (r != 0) {
    error = "connect to " + host + ":" + std::to_string(port) + ": " + std::strerror(errno);
    return TcpSocket();
  }
  ::fcntl(s.fd_, F_SETFL, flags & ~O_NONBLOCK);
  const int one = 1;
  ::setsockopt(s.fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return s;
}

IoResult TcpSocket::readSome(std::uint8_t* buf, std::size_t n, double timeout_s) noexcept {
  IoResult out;
  if (fd_ < 0) {
    out.status = IoStatus::kClosed;
    return out;
  }
  pollfd p{fd_, POLLIN, 0};
  int r;
  do {
    r = ::poll(&p, 1, toMs(timeout_s));
  } while (r < 0 && errno == EINTR);
  if (r == 0) return out;  // time-out
  if (r < 0) {
    out.status = IoStatus::kError;
    out.error = std::string("poll: ") + std::strerror(errno);
    return out;
  }
  ssize_t k;
  do {
    k = ::recv(fd_, buf, n, MSG_DONTWAIT);
  } while (k < 0 && errno == EINTR);
  if (k > 0) {
    out.status = IoStatus::kData;
    out.bytes = static_cast<std::size_t>(k);
  } else if (k == 0) {
    out.status = IoStatus::kClosed;
  } else if (errno == EAGAIN || errno == EWOULDBLOCK) {
    out.status = IoStatus::kTimeout;
  } else {
    out.status = errno == ECONNRESET ? IoStatus::kClosed : IoStatus::kError;
    out.error = std::string("recv: ") + std::strerror(errno);
  }
  return out;
}

bool TcpSocket::writeAll(const void* data, std::size_t n, double timeout_s,
                         std::string& error) noexcept {
  const auto* p = static_cast<const std::uint8_t*>(data);
  const double deadline = nowS() + timeout_s;
  while (n > 0) {
    if (fd_ < 0) {
      error = "socket closed";
      return false;
    }
    const ssize_t k = ::send(fd_, p, n, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (k > 0) {
      p += k;
      n -= static_cast<std::size_t>(k);
      continue;
    }
    if (k < 0 && errno == EINTR) continue;
    if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      const double left = deadline - nowS();
      pollfd pf{fd_, POLLOUT, 0};
      if (left <= 0 || ::poll(&pf, 1, toMs(left)) <= 0) {
        error = "send timed out";
        return false;
      }
      continue;
    }
    error = std::string("send: ") + std::strerror(errno);
    return false;
  }
  return true;
}

long TcpSocket::trySend(const void* data, std::size_t n) noexcept {
  if (fd_ < 0) return -1;
  ssize_t k;
  do {
    k = ::send(fd_, data, n, MSG_NOSIGNAL | MSG_DONTWAIT);
  } while (k < 0 && errno == EINTR);
  if (k >= 0) return static_cast<long>(k);
  return (errno == EAGAIN || errno == EWOULDBLOCK) ? 0 : -1;
}

void TcpSocket::shutdown() noexcept {
  if (fd_ >= 0) ::shutdown(fd_, SHUT_RDWR);
}

void TcpSocket::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

TcpListener::TcpListener(const std::string& address, std::uint16_t port) {
  fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw makeError("socket: ", std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  if (::inet_pton(AF_INET, address.c_str(), &a.sin_addr) != 1) {
    ::close(fd_);
    throw makeError("TcpListener: '", address, "' is not an IPv4 address");
  }
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(fd_, 8) != 0) {
    const int e = errno;
    ::close(fd_);
    throw makeError("cannot listen on ", address, ":", port, ": ", std::strerror(e));
  }
  socklen_t len = sizeof a;
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
  port_ = ntohs(a.sin_port);
}

TcpListener::~TcpListener() {
  if (fd_ >= 0) ::close(fd_);
}

TcpSocket TcpListener::accept(double timeout_s) noexcept {
  pollfd p{fd_, POLLIN, 0};
  if (::poll(&p, 1, toMs(timeout_s)) <= 0) return TcpSocket();
  TcpSocket s(::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC));
  if (s.valid()) {
    const int one = 1;
    ::setsockopt(s.fd(), IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  }
  return s;
}

}  // namespace dangermap::hw::ur
