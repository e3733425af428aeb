#include "mimu/hub/recording/csv_frame_sink.hpp"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>

namespace mimu::hub {

namespace {
std::string error_for(const std::filesystem::path& p, const char* what) {
  return p.string() + ": " + what + ": " + std::strerror(errno);
}
}  // namespace

CsvFrameSink::CsvFrameSink(const std::filesystem::path& path, double flush_interval_s)
    : path_(path), flush_interval_ns_(static_cast<std::int64_t>(flush_interval_s * 1e9)) {
  file_ = std::fopen(path.c_str(), "w");
  if (!file_) throw std::runtime_error(error_for(path, "cannot create"));
  std::fprintf(file_, "%s\n", header());
}

CsvFrameSink::~CsvFrameSink() {
  try {
    close();
  } catch (...) {  // a destructor must not throw; close() reports to callers who ask
  }
}

const char* CsvFrameSink::header() {
  return "tick,time_ns,rate_hz,node,status,fresh,counter,device_time_ns,receive_time_ns,"
         "raw_gyr_x,raw_gyr_y,raw_gyr_z,raw_acc_x,raw_acc_y,raw_acc_z,has_mag,raw_mag_x,raw_mag_y,"
         "raw_mag_z,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,qw,qx,qy,qz,filter_flags";
}

void CsvFrameSink::write(const Frame& f) {
  if (!file_) throw std::runtime_error(path_.string() + ": write after close");
  for (std::size_t i = 0; i < f.nodes.size(); ++i) {
    const NodeFrame& n = f.nodes[i];
    const RawNodeSample& r = n.raw;
    std::fprintf(file_,
                 "%llu,%lld,%g,%zu,%u,%d,%u,%lld,%lld,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%d,%.9g,%.9g,"
                 "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%u\n",
                 static_cast<unsigned long long>(f.tick), static_cast<long long>(f.time_ns),
                 f.rate_hz, i, static_cast<unsigned>(r.status), n.fresh ? 1 : 0,
                 static_cast<unsigned>(r.counter), static_cast<long long>(r.device_time_ns),
                 static_cast<long long>(r.receive_time_ns), r.gyr.x(), r.gyr.y(), r.gyr.z(),
                 r.acc.x(), r.acc.y(), r.acc.z(), r.has_mag ? 1 : 0, r.mag.x(), r.mag.y(),
                 r.mag.z(), n.gyr.x(), n.gyr.y(), n.gyr.z(), n.acc.x(), n.acc.y(), n.acc.z(),
                 n.mag.x(), n.mag.y(), n.mag.z(), n.quat[0], n.quat[1], n.quat[2], n.quat[3],
                 static_cast<unsigned>(n.filter_flags));
  }
  if (std::ferror(file_)) throw std::runtime_error(error_for(path_, "write failed"));
  ++frames_;
  // Flush by frame time so that a killed hub loses at most one interval.
  if (f.time_ns - last_flush_ns_ >= flush_interval_ns_) {
    flush();
    last_flush_ns_ = f.time_ns;
  }
}

void CsvFrameSink::flush() {
  if (!file_) return;
  if (std::fflush(file_) != 0) throw std::runtime_error(error_for(path_, "flush failed"));
  // To the disk: a crash or a power loss costs at most one flush interval.
  if (::fsync(fileno(file_)) != 0) throw std::runtime_error(error_for(path_, "fsync failed"));
}

void CsvFrameSink::close() {
  if (!file_) return;
  const bool synced = std::fflush(file_) == 0 && ::fsync(fileno(file_)) == 0;
  const int rc = std::fclose(file_);
  file_ = nullptr;
  if (rc != 0 || !synced) throw std::runtime_error(error_for(path_, "close failed"));
}

}  // namespace mimu::hub
