// Stage adapters of module recognition2d: detect_parts_2d. The CLI calls
// RegisterRecognition2dStages once.
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterRecognition2dStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
