// Stage adapters of module maps: scan_graph, occupancy_map, elevation_map and
// mls_map. The CLI calls RegisterMapsStages once.
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterMapsStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
