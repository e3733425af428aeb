#include "mimu/hub/acquisition/queued_sink.hpp"

#include <exception>

namespace mimu::hub {

QueuedSink::QueuedSink(std::unique_ptr<FrameSink> sink, std::size_t capacity)
    : sink_(std::move(sink)), queue_(capacity), thread_([this] { run(); }) {}

QueuedSink::~QueuedSink() {
  close();
}

void QueuedSink::offer(const FrameEvent& event) {
  queue_.push(event.frame);
}

void QueuedSink::close() {
  if (closed_) return;
  closed_ = true;
  queue_.close();
  if (thread_.joinable()) thread_.join();
  try {
    sink_->close();
  } catch (const std::exception& e) {
    std::lock_guard lock(error_mutex_);
    if (error_.empty()) error_ = e.what();
  }
}

std::string QueuedSink::error() const {
  std::lock_guard lock(error_mutex_);
  return error_;
}

void QueuedSink::run() {
  bool failed = false;
  for (;;) {
    auto frame = queue_.pop(std::chrono::milliseconds(200));
    if (!frame) {
      if (queue_.closed() && queue_.size() == 0) break;
      continue;
    }
    if (failed) continue;  // keep draining so the producer never notices
    try {
      sink_->write(**frame);
      written_.store(sink_->frames_written());
    } catch (const std::exception& e) {
      std::lock_guard lock(error_mutex_);
      error_ = e.what();
      failed = true;
    }
  }
}

}  // namespace mimu::hub
