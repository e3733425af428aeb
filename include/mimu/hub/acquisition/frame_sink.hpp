// The seams between the pipeline and what consumes its frames.
//
// FrameConsumer is what the acquisition thread calls once per tick: it must
// return at once (queue and go). FrameSink is a slow, blocking writer (a file
// recorder) that the hub runs on its own thread behind a bounded queue
// (QueuedSink). The HDF5 recorder of the devices part has FrameSink's shape.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mimu/hub/acquisition/frame.hpp"

namespace mimu::hub {

/// A value a pipeline stage (a plugin) derived from one frame: `name` is the
/// channel, `node` the node index or -1 for a chain-wide value.
struct ChannelValue {
  std::string source;  // the plugin instance id
  std::string name;
  int node = -1;
  double value = 0.0;
  std::uint64_t tick = 0;
};

/// What the pipeline hands every consumer per tick (shared, never copied).
struct FrameEvent {
  std::shared_ptr<const Frame> frame;
  std::shared_ptr<const std::vector<ChannelValue>> derived;  // may be empty, never null
};

class FrameConsumer {
 public:
  virtual ~FrameConsumer() = default;
  /// Called from the acquisition thread; must not block.
  virtual void offer(const FrameEvent& event) = 0;
};

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void write(const Frame& frame) = 0;
  virtual void flush() {}
  virtual void close() {}
  virtual std::uint64_t frames_written() const = 0;
};

/// A pipeline stage between fusion and the consumers (the plugin host): it
/// sees every frame and may add derived values. A failing part reports its
/// message in `failures` and is removed by the stage itself.
class FrameStage {
 public:
  virtual ~FrameStage() = default;
  virtual void process(const Frame& frame, std::vector<ChannelValue>& out,
                       std::vector<std::string>& failures) = 0;
};

}  // namespace mimu::hub
