// On-board recording of the hub's frames at full rate to HDF5,
// crash-safe: a kill -9 loses at most the last flush interval and the file
// still opens.
//
// How: HDF5's single-writer/multiple-reader (SWMR) mode. Every object is
// created up front (latest file format, chunked datasets with an unlimited
// first dimension), then the file switches to SWMR writing, after which
// HDF5 orders its metadata writes so that the file on disk is a consistent
// HDF5 file after every flush: a reader (also a live one, while recording
// goes on) sees every row up to the last flush. Frames are buffered in
// memory and appended in one block per dataset at every flush, at least
// every flush_interval_s of frame time, so the cost per frame is a copy.
// After a crash the file is still marked as open for SWMR writing; the io
// readers open hub files in SWMR-read mode, which accepts that.
//
// Layout (docs/formats.md, "Hub recording"): root datasets tick, time_ns,
// rate_hz; one group per node in the BROAD layout (imu_gyr, imu_acc, imu_mag
// calibrated, time_ns) plus raw_gyr/raw_acc/raw_mag, est_quat, counter,
// device_time_ns, receive_time_ns, status and filter_flags.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <vector>

#include "mimu/hub/acquisition/frame.hpp"
#include "mimu/hub/acquisition/node_source.hpp"

namespace mimu::hub {

struct RecorderOptions {
  std::filesystem::path path;
  std::vector<NodeInfo> nodes;
  double flush_interval_s = 1.0;
  nlohmann::json metadata;  // stored as the root attribute `metadata` (JSON text)
};

/// Root attribute `format` of a hub recording.
inline constexpr const char* kHubRecordingFormat = "mimu-hub-recording";
inline constexpr int kHubRecordingVersion = 1;

class Recorder {
 public:
  /// Creates (truncates) the file and all its objects. Throws io::IoError
  /// naming the file on failure, std::invalid_argument for bad options.
  explicit Recorder(RecorderOptions options);
  ~Recorder();  // closes (errors are logged to stderr, not thrown)
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  /// Appends one frame; flushes when flush_interval_s of frame time has
  /// passed since the last flush. Throws std::invalid_argument when the frame
  /// has a different node count, io::IoError when the write fails, and
  /// std::logic_error after close().
  void write(const Frame& frame);
  /// Writes the buffered frames and flushes the file.
  void flush();
  /// Flushes and closes; further writes throw. Idempotent.
  void close();
  /// Frames accepted by write().
  std::uint64_t frames_written() const { return written_.load(); }
  /// Frames on disk as of the last flush.
  std::uint64_t frames_flushed() const { return flushed_.load(); }
  const std::filesystem::path& path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::mutex mutex_;
  std::atomic<std::uint64_t> written_{0}, flushed_{0};
};

}  // namespace mimu::hub
