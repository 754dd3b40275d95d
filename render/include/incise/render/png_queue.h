// Asynchronous PNG writing: the simulation hands images over and goes on stepping while a
// worker thread compresses and writes them.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <mutex>
#include <string>
#include <thread>
#include <utility>

#include "incise/render/renderer.h"

namespace incise::render {

/// A bounded queue of images to write as PNG files by one worker thread. Images are written
/// in the order they were pushed. An error (disk full, bad directory) is kept and rethrown by
/// the next push() or flush(); later images are dropped once an error has happened.
class PngWriterQueue {
public:
  /// @param[in] maxPending       push() blocks while this many images wait (>= 1)
  /// @param[in] compressionLevel zlib level 0..9 (1: fast, files ~20% larger than at 6)
  explicit PngWriterQueue(std::size_t maxPending = 4, int compressionLevel = 1);
  /// Writes what is still queued, then joins the worker. Errors at this point are dropped;
  /// call flush() first to see them.
  ~PngWriterQueue();
  PngWriterQueue(const PngWriterQueue&) = delete;
  PngWriterQueue& operator=(const PngWriterQueue&) = delete;

  /// Queues @p image for @p path (moved in; no copy). Blocks while maxPending images wait.
  /// Rethrows an error from an earlier write.
  void push(Image image, std::string path);
  /// Blocks until every queued image is written; rethrows the first write error.
  void flush();
  /// Number of images queued or being written.
  std::size_t pending() const;

private:
  void run();

  std::size_t maxPending_;
  int level_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;  // worker: work arrived or stopping
  std::condition_variable space_; // producers: room in the queue or all done
  std::deque<std::pair<Image, std::string>> queue_;
  std::size_t busy_ = 0; // images taken by the worker and not yet written
  bool stop_ = false;
  std::exception_ptr error_;
  std::thread worker_;
};

/// Writes @p image as a PNG with zlib level @p compressionLevel (0..9), temporary name then
/// rename. writePng(image, path) uses level 6.
void writePng(const Image& image, const std::string& path, int compressionLevel);

} // namespace incise::render
