#include "mimu/io/file_format.hpp"

#include <algorithm>
#include <cctype>
#include <filesystem>

namespace mimu::io {

std::string lower_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

FileFormat file_format(const std::string& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".hdf5" || ext == ".h5") return FileFormat::kHdf5;
  if (ext == ".csv") return FileFormat::kCsv;
  return FileFormat::kUnknown;
}

}  // namespace mimu::io
