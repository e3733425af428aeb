// A multi-node recording on disk, in any of the layouts mimu meets:
//
// - a multi-node HDF5 file: one group per node with the BROAD datasets
//   (`imu_gyr`, `imu_acc`, optional `imu_mag`), the time as a file-level
//   `time_s` / `time_ns` dataset or `sampling_rate` attribute (or the same
//   inside each group), as the qmt full-body example is stored;
// - a hub recording (`mimu hub --record`, docs/formats.md): one group per
//   node, root attribute format = mimu-hub-recording;
// - one BROAD-layout file per node, named as `mimu simulate` names them
//   (<stem>_<node>.hdf5 beside <stem>_<node>.calibration.json), or
//   <dir>/<node>.hdf5 in a folder.
//
// A node map renames: model node -> node name in the recording (a JSON object
// {"pelvis": "hip", ...} in a file, or "pelvis=hip,thigh_r=upper_leg_right"
// inline). Nodes the map does not name are looked up under their own name.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "mimu/body/node_series.hpp"
#include "mimu/body/skeleton.hpp"

namespace mimu::body {

struct NodeMap {
  std::string source;                        // file or "--map" for messages
  std::map<std::string, std::string> nodes;  // model node -> recording node
  /// A map file can also describe this recording's strapping, which the
  /// model's node_axes (written for another suit) do not: "drop_node_axes":
  /// true forgets all of them (the calibration then finds every mounting from
  /// gravity and the joints' axes), "node_axes": {"<model node>": {...}}
  /// gives new ones (the model's node_axes syntax).
  bool drop_node_axes = false;
  nlohmann::json node_axes = nlohmann::json::object();
  /// The recording's name of a model node.
  std::string lookup(const std::string& model_node) const;
};

/// Reads a map from a JSON file or an inline "a=b,c=d" list; BodyError naming
/// the file and entry. With a model, every key must be one of its nodes.
NodeMap read_node_map(const std::string& spec, const BodyModel* model = nullptr);

/// The model with the map's node_axes changes applied.
BodyModel apply_map(const BodyModel& model, const NodeMap& map);

enum class SessionLayout { kMultiNodeFile, kHubRecording, kNodeFiles };
const char* layout_name(SessionLayout l);

struct SessionInput {
  SessionLayout layout = SessionLayout::kNodeFiles;
  std::string input;                      // as given
  std::vector<std::string> available;     // the recording's node names
  std::vector<std::string> files;         // per model segment: the file it lives in
  std::vector<std::string> file_nodes;    // per model segment: its name in the recording
  std::vector<io::Recording> recordings;  // per model segment
  /// Every node has magnetometer samples (else a run can only be 6D).
  bool has_magnetometer = false;
  /// Files to store a calibration in (one per node file, or the one file).
  std::vector<std::string> store_targets() const;
};

/// Node names of a multi-node HDF5 file (groups holding imu_gyr), empty for a
/// one-node file.
std::vector<std::string> multi_node_groups(const std::string& path);

/// Reads every model segment's node. BodyError naming the input, the segment,
/// the node looked for and the nodes the recording has, when one is missing.
SessionInput read_session(const std::string& in, const BodyModel& model, const NodeMap& map = {});

/// Each model segment's node file for the per-node layout, in model order;
/// BodyError listing what is missing.
std::vector<std::string> node_files(const std::string& in, const BodyModel& model,
                                    const NodeMap& map = {});

/// Fuses every node. Times are the file's own seconds (time_s, time_ns / 1e9,
/// or sample / rate from 0); a hub recording's monotonic clock is counted
/// from its first tick. With foot_stance_update the feet are fused with the
/// robust filter's stance-phase gravity update (segment_run_options).
std::vector<NodeSeries> fuse_session(const SessionInput& s, const BodyModel& model,
                                     const eval::RunOptions& opt, bool foot_stance_update = false);

}  // namespace mimu::body
