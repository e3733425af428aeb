// What `mimu hub` plugs into the hub's seams: the run-time plugin host
// (plugin_host.hpp, loading only from the configured folders) and recording
// to HDF5 in SWMR mode (recorder.hpp) for .hdf5/.h5 names, CSV otherwise.
#pragma once

#include <memory>

#include "mimu/hub/hub.hpp"

namespace mimu::hub {

std::shared_ptr<PluginService> plugin_host_service(const HubOptions& options);
SinkFactory hdf5_or_csv_sink_factory();

}  // namespace mimu::hub
