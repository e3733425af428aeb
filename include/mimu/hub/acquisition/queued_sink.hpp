// Runs a FrameSink on its own thread behind a bounded queue, so that a slow
// disk never stalls acquisition: when the queue is full the oldest frame is
// dropped and counted (the recording then shows the gap by its tick numbers).
#pragma once

#include <atomic>
#include <memory>
#include <string>
#include <thread>

#include "mimu/hub/acquisition/bounded_queue.hpp"
#include "mimu/hub/acquisition/frame_sink.hpp"

namespace mimu::hub {

class QueuedSink : public FrameConsumer {
 public:
  /// `capacity` frames of slack (the hub uses 4 s of frames at the top rate).
  QueuedSink(std::unique_ptr<FrameSink> sink, std::size_t capacity);
  ~QueuedSink() override;
  QueuedSink(const QueuedSink&) = delete;
  QueuedSink& operator=(const QueuedSink&) = delete;

  void offer(const FrameEvent& event) override;
  /// Writes what is queued, then closes the sink and joins its thread.
  void close();

  std::uint64_t dropped() const { return queue_.dropped(); }
  std::uint64_t frames_written() const { return written_.load(); }
  /// The sink's last error ("" while none); after an error frames are discarded.
  std::string error() const;

 private:
  void run();

  std::unique_ptr<FrameSink> sink_;
  BoundedQueue<std::shared_ptr<const Frame>> queue_;
  std::atomic<std::uint64_t> written_{0};
  mutable std::mutex error_mutex_;
  std::string error_;
  std::thread thread_;
  bool closed_ = false;
};

}  // namespace mimu::hub
