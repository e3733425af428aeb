// A multi-node recording on disk: one BROAD-layout file per node, named as
// `mimu simulate` names them (<stem>_<node>.hdf5 beside <stem>_<node>
// .calibration.json), or <dir>/<node>.hdf5 in a folder.
#pragma once

#include <string>
#include <vector>

#include "mimu/body/node_series.hpp"
#include "mimu/body/skeleton.hpp"

namespace mimu::body {

/// Each model segment's node file, in model order; BodyError listing what is
/// missing. `in` is the session's base path (walk.hdf5 for walk_pelvis.hdf5,
/// ...) or a folder.
std::vector<std::string> node_files(const std::string& in, const BodyModel& model);

/// Reads and fuses every node of the session (the sensor calibration JSON
/// beside each file is applied when present).
std::vector<NodeSeries> fuse_session(const std::vector<std::string>& files, const BodyModel& model,
                                     const eval::RunOptions& opt);

}  // namespace mimu::body
