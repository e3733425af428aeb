// A FrameSink writing one CSV row per node per frame: the hub's recorder for
// .csv names, and what `mimu client --record` writes. It
// keeps every field of a frame (the three times per sample included), so a
// test can check that a recording holds every frame it should.
#pragma once

#include <cstdio>
#include <filesystem>

#include "mimu/hub/acquisition/frame_sink.hpp"

namespace mimu::hub {

class CsvFrameSink : public FrameSink {
 public:
  /// Throws std::runtime_error naming the file when it cannot be created.
  explicit CsvFrameSink(const std::filesystem::path& path, double flush_interval_s = 1.0);
  ~CsvFrameSink() override;
  CsvFrameSink(const CsvFrameSink&) = delete;
  CsvFrameSink& operator=(const CsvFrameSink&) = delete;

  void write(const Frame& frame) override;
  void flush() override;
  void close() override;
  std::uint64_t frames_written() const override { return frames_; }

  static const char* header();

 private:
  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  std::int64_t flush_interval_ns_;
  std::int64_t last_flush_ns_ = 0;
  std::uint64_t frames_ = 0;
};

}  // namespace mimu::hub
