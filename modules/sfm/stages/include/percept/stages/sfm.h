// Stage adapters of module sfm: `sfm` (the incremental mapper).
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterSfmStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
