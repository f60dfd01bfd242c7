#include "percept/stages/core.h"
#include "stages_internal.h"

namespace percept::stages {

Status RegisterCoreStages(pipeline::StageRegistry& registry) {
  for (auto make : {ImportImagesStage, ImportModelStage, ExportStage, EvaluateStage}) {
    PERCEPT_RETURN_IF_ERROR(registry.Register(make()));
  }
  return Status::Ok();
}

}  // namespace percept::stages
