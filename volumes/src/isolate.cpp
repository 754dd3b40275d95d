// runIsolated: fork, run the decode in the child, send its result back through a pipe.
#include "isolate.h"

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <stdexcept>
#include <sys/wait.h>
#include <unistd.h>

#include "incise/base/error.h"

namespace incise::volumes::detail {

void ByteReader::need(std::size_t n) const {
  if (n > in.size() - at) throw std::runtime_error("child process result is shorter than expected");
}

namespace {
bool writeAll(int fd, const char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    p += w;
    n -= std::size_t(w);
  }
  return true;
}

/// The last non-empty line of what the child wrote to stderr (the assertion text).
std::string lastLine(std::FILE* f) {
  if (!f) return "";
  std::fflush(f);
  std::fseek(f, 0, SEEK_END);
  const long size = std::ftell(f);
  const long from = size > 4096 ? size - 4096 : 0;
  std::fseek(f, from, SEEK_SET);
  std::string text(std::size_t(size - from), '\0');
  text.resize(std::fread(text.data(), 1, text.size(), f));
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  const std::size_t nl = text.rfind('\n');
  std::string line = nl == std::string::npos ? text : text.substr(nl + 1);
  if (line.size() > 300) line = line.substr(0, 300) + "...";
  return line;
}
} // namespace

std::string runIsolated(const std::string& path, const std::string& decoder,
                        const std::function<std::string()>& work, int timeoutSeconds) {
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("pipe() failed for " + path);
  std::FILE* errFile = std::tmpfile(); // the child's stderr, to quote an assertion
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    if (errFile) std::fclose(errFile);
    throw std::runtime_error("fork() failed for " + path);
  }
  if (pid == 0) {
    // Child: no return from here; _exit skips the parent's atexit handlers and destructors.
    ::close(fds[0]);
    if (errFile) ::dup2(::fileno(errFile), 2);
    if (timeoutSeconds > 0) ::alarm(unsigned(timeoutSeconds)); // SIGALRM ends the child
    char tag = 'O';
    std::string body;
    try {
      body = work();
    } catch (const InputError& e) {
      tag = 'E';
      body = e.what();
    } catch (const std::exception& e) {
      tag = 'X';
      body = e.what();
    }
    const bool ok = writeAll(fds[1], &tag, 1) && writeAll(fds[1], body.data(), body.size());
    ::close(fds[1]);
    ::_exit(ok ? 0 : 3);
  }
  ::close(fds[1]);
  std::string got;
  char buf[1 << 16];
  while (true) {
    const ssize_t r = ::read(fds[0], buf, sizeof buf);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    got.append(buf, std::size_t(r));
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  const std::string said = lastLine(errFile);
  if (errFile) std::fclose(errFile);
  const bool clean = WIFEXITED(status) && WEXITSTATUS(status) == 0 && !got.empty();
  if (!clean) {
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM)
      throw InputError(path + ": " + decoder + " did not finish reading this file within " +
                       std::to_string(timeoutSeconds) +
                       " s (a damaged file can make it loop); the file is corrupt: re-export "
                       "it, or remove it from the folder");
    std::string how = WIFSIGNALED(status)
                          ? std::string("was killed by signal ") + std::to_string(WTERMSIG(status)) +
                                " (" + strsignal(WTERMSIG(status)) + ")"
                          : "exited with status " + std::to_string(WEXITSTATUS(status));
    throw InputError(path + ": " + decoder + " failed on this file (its decoder " + how +
                     (said.empty() ? "" : ": " + said) +
                     "); the file is corrupt: re-export it from the scanner or archive, or "
                     "remove it from the folder");
  }
  const char tag = got[0];
  got.erase(0, 1);
  if (tag == 'E') throw InputError(got);
  if (tag == 'X') throw std::runtime_error(got);
  return got;
}

} // namespace incise::volumes::detail
