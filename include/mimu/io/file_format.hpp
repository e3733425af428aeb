// Which file format a path names, by its extension (case-insensitive): the
// one place that knows the extensions readers, writers and folder scans take.
#pragma once

#include <string>

namespace mimu::io {

enum class FileFormat { kUnknown, kHdf5, kCsv };

/// .hdf5 and .h5 are HDF5, .csv is CSV; anything else is kUnknown.
FileFormat file_format(const std::string& path);

/// The path's extension, lower case, with its dot ("" when there is none).
std::string lower_extension(const std::string& path);

}  // namespace mimu::io
