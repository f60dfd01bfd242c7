#include "maps_stages_internal.h"
#include "percept/stages/maps.h"

namespace percept::stages {

Status RegisterMapsStages(pipeline::StageRegistry& registry) {
  for (auto make : {ScanGraphStage, OccupancyMapStage, ElevationMapStage, MlsMapStage}) {
    PERCEPT_RETURN_IF_ERROR(registry.Register(make()));
  }
  return Status::Ok();
}

}  // namespace percept::stages
