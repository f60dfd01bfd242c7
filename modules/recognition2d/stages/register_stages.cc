#include "percept/stages/recognition2d.h"
#include "recognition2d_stages_internal.h"

namespace percept::stages {

Status RegisterRecognition2dStages(pipeline::StageRegistry& registry) {
  for (auto make : {DetectParts2dStage, Landmarks2dStage}) {
    PERCEPT_RETURN_IF_ERROR(registry.Register(make()));
  }
  return Status::Ok();
}

}  // namespace percept::stages
