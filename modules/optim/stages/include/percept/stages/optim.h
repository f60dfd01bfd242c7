// Stage adapters of module optim: `bundle_adjustment`. The CLI calls
// RegisterOptimStages once.
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterOptimStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
