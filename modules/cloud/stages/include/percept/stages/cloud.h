// Stage adapters of module cloud: load_cloud, filter, normals and register.
// The CLI calls RegisterCloudStages once.
#pragma once

#include "percept/core/status.h"
#include "percept/pipeline/stage.h"

namespace percept::stages {

Status RegisterCloudStages(pipeline::StageRegistry& registry);

}  // namespace percept::stages
