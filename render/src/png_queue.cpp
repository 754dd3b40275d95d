// The writer thread of PngWriterQueue. Compression runs outside the lock so producers only
// wait when the queue is full.
#include "incise/render/png_queue.h"

#include <stdexcept>

namespace incise::render {

PngWriterQueue::PngWriterQueue(std::size_t maxPending, int compressionLevel)
    : maxPending_(maxPending), level_(compressionLevel) {
  if (maxPending_ < 1)
    throw std::invalid_argument("PngWriterQueue: maxPending must be at least 1");
  if (level_ < 0 || level_ > 9)
    throw std::invalid_argument("PngWriterQueue: compressionLevel " + std::to_string(level_) +
                                " is outside 0..9");
  worker_ = std::thread([this] { run(); });
}

PngWriterQueue::~PngWriterQueue() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  worker_.join();
}

void PngWriterQueue::push(Image image, std::string path) {
  std::unique_lock<std::mutex> lock(mutex_);
  space_.wait(lock, [this] { return error_ || queue_.size() + busy_ < maxPending_; });
  if (error_)
    std::rethrow_exception(error_);
  queue_.emplace_back(std::move(image), std::move(path));
  lock.unlock();
  wake_.notify_one();
}

void PngWriterQueue::flush() {
  std::unique_lock<std::mutex> lock(mutex_);
  space_.wait(lock, [this] { return error_ || (queue_.empty() && busy_ == 0); });
  if (error_) {
    // Report once: the error is handed to the caller and the queue is usable again.
    std::exception_ptr error = error_;
    error_ = nullptr;
    queue_.clear();
    std::rethrow_exception(error);
  }
}

std::size_t PngWriterQueue::pending() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queue_.size() + busy_;
}

void PngWriterQueue::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    wake_.wait(lock, [this] { return stop_ || !queue_.empty(); });
    if (queue_.empty())
      return; // stopping and nothing left to write
    std::pair<Image, std::string> job = std::move(queue_.front());
    queue_.pop_front();
    ++busy_;
    lock.unlock();
    std::exception_ptr error;
    try {
      writePng(job.first, job.second, level_);
    } catch (...) {
      error = std::current_exception();
    }
    lock.lock();
    --busy_;
    if (error && !error_) {
      error_ = error;
      queue_.clear(); // later frames of a failing output are not worth writing
    }
    space_.notify_all();
  }
}

} // namespace incise::render
