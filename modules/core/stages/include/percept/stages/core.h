// Stage adapters of module core: import_images, import_model, export and
// evaluate. The CLI calls RegisterCoreStages once.
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterCoreStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
